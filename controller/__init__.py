"""liptrack's controller package: the stabilizer of Kajita et al. (IROS 2010).

Kept free of heavy imports: importing ``controller`` (or ``controller.wire``)
does not load Zenoh, MuJoCo, Pinocchio or Viser.
"""

__version__ = "0.1.0"
