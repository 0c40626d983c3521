"""Running the closed loop: the batched engine, its run monitor, the log, and the entry points.

``engine.run_batch`` advances B variants in lock step on ``mujoco.batch``; ``monitor``
watches a run (divergence, stop hits, saturation episodes, failures); ``log`` holds the
log and results (and re-exports the rig's frame and events, ``twin.rig.frame``);
``contract`` checks a controller against the controller contract once per run;
``control`` calls it at each sample, and ``trace`` keeps where a failing one failed (its
frames in the user's files, carried with the failure);
``simulate.simulate`` is one variant, the Python entry point; ``export.log_from_run`` turns
a run into a rig log; ``wiring.wire_rig`` builds and hooks up the rig and its monitor for
the engine and the environment.  The dm_control environment on the same rig component reads the
scenarios, so it is ``twin.scenarios.env``, a layer up.
"""
