"""Reader stages: recordings in, frames out."""
