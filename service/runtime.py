"""The controller's long-lived parts: Ray connection, ledger, store and dispatch loop."""

from __future__ import annotations

import logging
import os
import signal
import threading

from graspgrid.grippers.resolver import GripperResolver
from graspgrid.io.results_store import ResultsStore
from scheduler.dispatch import Scheduler
from scheduler.ledger import Ledger
from scheduler.raycluster import connect_ray

from .cost_memo import CostMemo
from .cpu_slots import CpuSlots
from .settings import Settings

log = logging.getLogger("graspgrid.service")


class Controller:
    """Owns one ledger + store and runs the scheduler on the connected Ray cluster."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.ray_info: dict = {}
        self.ledger: Ledger | None = None
        self.store: ResultsStore | None = None
        self.grippers: GripperResolver | None = None
        self.scheduler: Scheduler | None = None
        self.cpu = CpuSlots(settings.max_cpu_requests, settings.cpu_wait_s)
        self.costs = CostMemo()  # the planner's CPU-hour estimates per job spec (confirm threshold)

    def claim_ledger(self) -> Ledger:
        """Open the ledger as its one owner (raises :class:`~graspgrid.errors.LedgerLockedError`
        while another controller or dispatcher holds it); idempotent."""
        if self.ledger is None:
            d = os.path.dirname(os.path.abspath(self.settings.ledger))
            os.makedirs(d, exist_ok=True)
            self.ledger = Ledger(self.settings.ledger, owner=True)
        return self.ledger

    def start(self) -> Controller:
        s = self.settings
        self.claim_ledger()  # first: a second controller on this ledger stops here, before touching Ray
        self.store = ResultsStore(s.store)
        self.grippers = self.store.grippers  # built-ins + the grippers uploaded to this store
        # ray.init installs its own SIGTERM handler (exit at once); keep the server's graceful one.
        prev = signal.getsignal(signal.SIGTERM) if threading.current_thread() is threading.main_thread() else None
        self.ray_info = connect_ray(s.ray_address, num_workers=s.local_workers, node_ip=s.node_ip)
        if prev is not None:
            signal.signal(signal.SIGTERM, prev)
        self.scheduler = Scheduler(
            self.ledger,
            self.store,
            max_in_flight=s.max_in_flight or None,
            max_retries=s.max_retries,
            max_submissions=s.max_submissions,
        ).start()
        log.info("controller up: store %s, ledger %s, ray %s", self.store.display_uri, s.ledger, self.ray_info)
        return self

    def stop(self) -> None:
        if self.scheduler:
            self.scheduler.stop()
        if self.ledger:
            self.ledger.close()  # releases the ledger lock
            self.ledger = None
