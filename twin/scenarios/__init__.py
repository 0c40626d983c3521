"""The paper's experiments as data and everything that runs and judges them.

``registry`` (the scenarios: plant options, reference, targets, duration, default
controllers), ``controllers`` (controller SPECs: the built-ins and yours), ``parameters``
(the named parameters of a run or a sweep variant, one validation for both),
``plant_file`` (the ``--plant`` TOML file of plant parameter values), ``runs`` (running a
scenario for any controller), ``metrics`` (pure functions of logged arrays),
``reproduce`` (every scenario, then the claims table) and ``env`` (the dm_control
environment of the ``tracking`` and ``position`` tasks).
"""
