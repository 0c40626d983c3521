"""The robustness scorecard (``twin score``): a battery of criteria, run batched, scored."""
