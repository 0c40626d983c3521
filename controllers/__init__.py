"""Controllers for the passive-jointed arm (numpy and the twin's kernels; never mujoco).

In the package's layers (docs/layout.md "Layers") the controllers sit beside ``twin.rig``, above
``twin.plant``: a control law may use the analytic model (``twin.plant.nominal``,
``twin.plant.dynamics``, ``twin.plant.params``) and nothing of the rig, the simulation or
the scenarios; ``twin.sim`` runs it against the rig.
"""

from twin.controllers.base import Controller, NoControl, Observation

__all__ = ["Controller", "NoControl", "Observation"]
