"""Running the closed loop: the batched engine, its run monitor, the log, and the entry points.

``engine.run_batch`` advances B variants in lock step on ``mujoco.batch``; ``monitor``
watches a run (divergence, stop hits, saturation episodes, failures); ``log`` holds the
per-sample frame layout, the log, events and results; ``contract`` checks a controller
against the controller contract once per run; ``simulate.simulate`` is one variant, the
Python entry point; ``env`` is the dm_control environment on the same rig component;
``wiring.wire_rig`` builds and hooks up the rig and its monitor for both.
"""
