"""Robustness sweeps.

``spec`` says what is varied (grid, Monte Carlo, the TOML file); ``run`` runs it:
``run_chunk`` is the pure unit of work, ``run_sweep`` feeds it chunk by chunk to disk.
"""
