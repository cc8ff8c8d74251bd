"""The `fuzzyh-batch` command."""
