"""Rail finder stages and the on-track test."""
