"""Pictures.

Rerun streams (``streams``, one ``log_*`` per stream), the run recording and
its layout (``recording``), the sweep recording (``sweep``) and the paper's figures in
matplotlib (``report``).  Visualization only receives data; it never runs a simulation.
"""
