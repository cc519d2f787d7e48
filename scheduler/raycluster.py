"""Connecting the controller to Ray: join ``RAY_ADDRESS`` or start an embedded local Ray.

The embedded mode starts one local Ray node with ``num_workers`` CPUs (so at most that many
chunk tasks run at once) whose every server — GCS, raylet (node manager and object manager),
runtime-env agent, the workers' and the driver's gRPC servers — listens on 127.0.0.1 only.
No dashboard is started.

Why this takes two steps (Ray 2.61): its gRPC servers bind to the loopback interface only when
the node IP is exactly ``127.0.0.1``, and to every interface (``::``) for any other node IP,
127.0.0.2 included; but ``ray.init`` rewrites a node IP or address of 127.0.0.1 to the
machine's outward address (``services.resolve_ip_for_localhost``) unless Ray's single-machine
mode is on (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, the switch Ray uses on macOS and Windows,
read once at import into ``ray_constants.ENABLE_RAY_CLUSTER``). :func:`loopback_only` turns
that mode on for this process (the constant, as ``ray`` is usually imported by then) and its
children (the environment variable, which Ray's worker processes inherit).
``tests/security/test_ray_loopback.py`` lists the listening sockets of the whole process tree
and fails if any is on another address, so a Ray upgrade that changes this is caught.

Joining a cluster (``--ray-address`` / ``RAY_ADDRESS``) changes nothing here: that cluster is
fenced by Ray's token authentication (``RAY_AUTH_MODE=token``, Ray's default from 2.61, with the
same ``RAY_AUTH_TOKEN`` on every node and on the controller) and by the network
(docker-compose's internal network, the KubeRay manifests' NetworkPolicy); see the README.
"""

from __future__ import annotations

import logging
import os

import ray

LOOPBACK = "127.0.0.1"
DEFAULT_NODE_IP = LOOPBACK
SINGLE_MACHINE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def loopback_only() -> None:
    """Keep Ray from rewriting 127.0.0.1 in this process and the Ray processes it starts (see the module docstring)."""
    from ray._private import ray_constants

    os.environ[SINGLE_MACHINE_ENV] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False


def connect_ray(address: str | None = None, *, num_workers: int = 2, node_ip: str = DEFAULT_NODE_IP, namespace: str = "graspgrid") -> dict:
    """Initialise Ray in this process once; returns {"mode", "address", "cpus"}.

    Embedded with ``node_ip`` 127.0.0.1 (the default): every Ray port on loopback. Another
    ``node_ip`` is the operator's choice and is used as given (Ray then listens on every interface).
    """
    address = address or os.environ.get("RAY_ADDRESS") or None
    if not ray.is_initialized():
        kw = dict(namespace=namespace, log_to_driver=False, configure_logging=True, logging_level=logging.WARNING)
        if address:
            ray.init(address=address, **kw)
        else:
            if node_ip == LOOPBACK:
                loopback_only()
            # address="local": always a new instance, never an existing cluster found via /tmp/ray
            ray.init(address="local", num_cpus=num_workers, include_dashboard=False, _node_ip_address=node_ip, **kw)
    ctx = ray.get_runtime_context()
    gcs = ctx.gcs_address
    if not address and node_ip == LOOPBACK and not gcs.startswith(LOOPBACK + ":"):
        raise RuntimeError(f"the embedded Ray came up on {gcs}, not on loopback: refusing to run an open cluster")
    return {
        "mode": "cluster" if address else "embedded",
        "address": gcs,
        "cpus": int(ray.cluster_resources().get("CPU", 0)),
    }
