"""The arm itself: its description, Table 1, the analytic dynamics, the options, the model.

``arm`` (the ``twin arm v1`` descriptions, standard library only), ``params`` (ArmParams),
``dynamics`` (eqs. (37)-(39), batched numpy) and ``nominal`` (Table 1 read from the paper's
description without MuJoCo) import no MuJoCo, so controllers can use them; ``config`` holds
the plant options the description does not carry (``PlantConfig``); ``generate`` builds an
arm's MuJoCo model from its description (``mujoco.MjSpec``); ``mjcf`` compiles it for a
config and resolves the named elements once.
"""
