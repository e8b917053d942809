"""liptrack's controller: the stabilizer of Kajita et al. (IROS 2010).

Laid out by the paper's layers (Figs. 2, 3 and 10):

* :mod:`controller.estimation`: the servo layer's Kalman filter on the IMU and
  the measurements (foot wrenches, ZMP, CoM, ground frame, landing);
* :mod:`controller.posture_force`: the posture/force layer (eqs. 1-21);
* :mod:`controller.com_zmp`: the CoM/ZMP layer (eqs. 22-27);
* :mod:`controller.motion`: kinematics, IK and walking patterns;
* :mod:`controller.stabilizer`: the three layers each tick;
* :mod:`controller.daemon`: the service on Zenoh; :mod:`controller.params`:
  the rules for its parameters.

Everything but ``daemon`` is pure (no I/O). The controller imports the shared
interface (:mod:`liptrack`), never the tools or the dashboard.
"""
