"""Motion: frames and inverse kinematics (Fig. 4, Pinocchio), walking patterns
(Sec. II-B) by preview control, footstep plans, pattern files and checks."""
