"""`python -m fuzzyh_batch` runs the command line."""

from fuzzyh_batch.cli.main import main

main()
