"""Servo layer and measurement (Sec. II-C, IV-A): attitude Kalman filter on the
pelvis IMU, CoM estimator, measured foot wrenches and ZMP, the ground frame of
Fig. 8, and the landing / ground-height adaptation (liptrack's addition)."""
