"""The posture/force control layer (Sec. III, Fig. 3): chest posture control
(eqs. 1-3), the ZMP distributor (eqs. 4-13), the damping law (eq. 14), foot
torque control (eqs. 15-17) and foot force difference control (eqs. 18-21)."""
