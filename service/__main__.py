"""``python -m service``: run the controller (same as ``graspgrid serve``)."""

from .app import serve

serve()
