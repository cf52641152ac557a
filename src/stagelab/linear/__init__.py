"""Linear models: state space from M, D, K, W; modes; exact (ZOH) discretisation; FRD data."""
