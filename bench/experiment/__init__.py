"""The sampler-comparison experiment behind ``bench/compare_samplers.py``, in parts.

* :mod:`.settings` — configurations, budgets, checkpoints, the JSON/atomic-write helpers.
* :mod:`.reference` — the dense reference of one object, resumable chunk by chunk.
* :mod:`.stream` — one sampler × object part: batches of feasible samples, coverage state
  updated incrementally, checkpointed to disk after every batch.
* :mod:`.plan` — ``--plan``: rates measured on small pieces, the predicted wall time.
* :mod:`.figures` — mean ± std over objects, vs samples / CPU-seconds, a 0–100k zoom.
* :mod:`.claims` — the paper's statements, judged from the results.
"""
