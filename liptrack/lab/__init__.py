"""Tools that drive the services as an experimenter would: ``run`` (one headless
lockstep scenario judged from ground truth), ``experiment``, ``bench``,
``soak``, the batch trial pool and ``worker``, and ``up`` (the whole system)."""
