"""Distance estimator stages: homography, range matrices, FuzzyH and baselines."""
