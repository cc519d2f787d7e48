"""Helpers of the fast feasibility filter (:mod:`graspgrid.fastfilter`)."""
