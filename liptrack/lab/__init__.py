"""Tools that drive the services as an experimenter would: ``run`` (one headless
lockstep scenario judged from ground truth), ``experiment``, ``tune``, ``bench``,
``soak``, batch trials as Ray tasks (:mod:`.batch`) and ``up`` (the whole system)."""
