"""Pipeline files: the declarative description of a batch run."""
