"""Writer stages: a recording's results to files."""
