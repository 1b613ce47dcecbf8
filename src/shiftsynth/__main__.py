"""``python -m shiftsynth`` runs the command line."""

from shiftsynth.cli.main import entry

entry()  # entry() limits BLAS threads before numpy is imported
