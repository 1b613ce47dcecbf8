"""``python -m shiftsynth`` runs the command line."""

from shiftsynth.cli.main import entry

entry()
