"""liptrack: the system's shared interface, and the tools that drive its services.

The shared interface, which every service (controller, robot emulator,
dashboard, recorder) and a real robot's driver import, and which imports none
of them:

* :mod:`liptrack.wire`: every message on Zenoh (msgspec), the joint order and
  the key expressions;
* :mod:`liptrack.config`, :mod:`liptrack.configload`, :mod:`liptrack.params`:
  the TOML configuration, loaded once into frozen dataclasses and validated,
  and the controller's parameter table;
* :mod:`liptrack.net`, :mod:`liptrack.router`: opening Zenoh sessions, a router;
* :mod:`liptrack.cliargs`: the command-line conventions every service shares;
* :mod:`liptrack.maths`: rotations and polygon geometry;
* :mod:`liptrack.terrain_spec`, :mod:`liptrack.memstats`.

The tools, which drive the services and may import them:

* :mod:`liptrack.lab`: run, experiments, tune, bench, soak, batch trials on Ray, up;
* :mod:`liptrack.session`: recorder, replay, export, recover, 3D scenes;
* :mod:`liptrack.cli`: the ``liptrack`` command, a thin dispatcher.

Importing ``liptrack`` (or ``liptrack.wire``) loads no Zenoh, MuJoCo,
Pinocchio or Viser.
"""

__version__ = "0.1.0"
