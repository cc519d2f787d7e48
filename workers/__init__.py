"""Ray workers: thin adapters that run the core (:mod:`graspgrid.pipeline`) on one chunk."""
