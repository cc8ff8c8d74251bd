"""`fuzzyh-batch report`: accuracy and agreement of the estimators over a run."""
