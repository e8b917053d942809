"""The CoM/ZMP control layer (Sec. IV, Fig. 10): the linear inverted pendulum
with ZMP delay (eqs. 22-25), the step-response law (eq. 24) and the tracking
controller with pole placement (eqs. 26-27)."""
