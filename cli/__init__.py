"""The ``graspgrid`` command line; :mod:`cli.entry` is the console script's entry point."""
