"""The arm itself: Table 1 parameters, the analytic dynamics, the plant options, the MJCF model.

``params`` (ArmParams), ``dynamics`` (eqs. (37)-(39), batched numpy) and ``nominal`` (Table 1
read from the MJCF file without MuJoCo) import only numpy, so controllers can use them;
``config`` holds the plant options the MJCF cannot express (``PlantConfig``); ``mjcf``
compiles the MJCF with MuJoCo for a config and resolves the named elements once.
"""
