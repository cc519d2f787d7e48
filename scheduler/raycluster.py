"""Connecting the controller to Ray: join ``RAY_ADDRESS`` or start an embedded local Ray.

The embedded mode starts one local Ray node with ``num_workers`` CPUs (so at most
that many chunk tasks run at once), bound to a loopback address: Ray rewrites
127.0.0.1 to the machine's outward address, so the default node IP is 127.0.0.2,
which Linux routes to loopback and Ray leaves alone. No dashboard is started.
"""

from __future__ import annotations

import logging
import os

import ray

DEFAULT_NODE_IP = "127.0.0.2"


def connect_ray(address: str | None = None, *, num_workers: int = 2, node_ip: str = DEFAULT_NODE_IP, namespace: str = "graspgrid") -> dict:
    """Initialise Ray in this process once; returns {"mode", "address", "cpus"}."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    if not ray.is_initialized():
        kw = dict(namespace=namespace, log_to_driver=False, configure_logging=True, logging_level=logging.WARNING)
        if address:
            ray.init(address=address, **kw)
        else:
            # address="local": always a new instance, never an existing cluster found via /tmp/ray
            ray.init(address="local", num_cpus=num_workers, include_dashboard=False, _node_ip_address=node_ip, **kw)
    ctx = ray.get_runtime_context()
    return {
        "mode": "cluster" if address else "embedded",
        "address": ctx.gcs_address,
        "cpus": int(ray.cluster_resources().get("CPU", 0)),
    }
