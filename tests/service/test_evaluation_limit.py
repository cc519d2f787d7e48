"""POST /v1/evaluations counts toward GRASPGRID_MAX_ACTIVE_JOBS in the insert's transaction (no overshoot)."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

from graspgrid.io.results_store import ResultsStore
from scheduler.ledger import ActiveJobLimitError, Ledger
from service.models import EvaluationRequest
from service.routes_evaluations import _submit
from service.settings import Settings
from tests.scheduler.test_evaluations import _finished_reference_without_ray


def test_concurrent_evaluation_requests_stay_within_the_active_job_limit(tmp_path):
    ledger, store = Ledger(str(tmp_path / "ledger.sqlite")), ResultsStore(tmp_path / "store")
    try:
        ref_id = _finished_reference_without_ray(ledger, store)
        settings = Settings(dev_mode=True, max_active_jobs=1)
        n = 6
        start = threading.Barrier(n)

        def submit(seed: int):
            req = EvaluationRequest(reference_job_id=ref_id, sampler="uniform", n=10, seed=seed)
            start.wait()
            try:
                return _submit(req, ledger, store, settings, None)
            except ActiveJobLimitError as e:
                return e

        with ThreadPoolExecutor(n) as pool:
            results = list(pool.map(submit, range(n)))
        created = [r for r in results if not isinstance(r, ActiveJobLimitError)]
        assert len(created) == 1 and created[0][1] and created[0][0].state == "queued"
        assert len(results) - len(created) == n - 1 and ledger.count_active() == 1
    finally:
        ledger.close()
