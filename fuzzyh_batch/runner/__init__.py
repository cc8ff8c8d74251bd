"""The batch runner: recordings through the stages, results and a manifest out."""
