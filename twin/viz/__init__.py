"""Pictures.

Rerun streams (``streams``, one ``log_*`` per stream), the run recording and its layout
(``recording``), a replay's rig-against-twin recording (``replay_recording``), the
paper's figures in matplotlib (``report``) and a sweep's PNGs
(``sweep_png``, drawing what ``sweep_data`` selects).  Visualization only receives data; it
never runs a simulation.
"""
