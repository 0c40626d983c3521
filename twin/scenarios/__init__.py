"""The paper's experiments as data and everything that runs and judges them.

``registry`` (the scenarios: plant options, reference, targets, duration, default
controllers), ``parameters`` (the named parameters of a run or a sweep variant, one
validation for both), ``runs`` (running a scenario for any controller), ``metrics`` (pure
functions of logged arrays) and ``reproduce`` (every scenario, then the claims table).
"""
