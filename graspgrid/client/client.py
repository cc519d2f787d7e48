"""The :class:`Client`: one method per route of the /v1 API, over one httpx connection pool; results as
:mod:`~graspgrid.client.models`, non-2xx responses as :mod:`~graspgrid.client.errors` (package docstring: usage)."""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import httpx

from graspgrid.client.errors import ApiError, JobFailed, NotFound, Unavailable
from graspgrid.client.http import drop_none, raise_for_status, read_body
from graspgrid.client.models import Benchmark, Evaluation, GraspSetInfo, GripperInfo, Job, Manifest, ObjectInfo, Plan
from graspgrid.client.progress import WaitProgress

MESH_FORMATS = ("obj", "stl", "ply", "glb", "off")


class Client:
    """The /v1 API at ``base_url`` with bearer ``token`` (None: a dev-mode service). ``timeout`` [s] per request;
    ``transport`` (an httpx transport) for tests. Use as a context manager, or call :meth:`close`."""

    def __init__(self, base_url: str, token: str | None = None, *, timeout: float = 60.0, transport: httpx.BaseTransport | None = None):
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers, timeout=timeout, transport=transport)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def _call(self, method: str, url: str, **kw: Any) -> httpx.Response:
        return raise_for_status(self.http.request(method, url, **kw))

    def _json(self, method: str, url: str, **kw: Any) -> dict:
        return self._call(method, url, **kw).json()

    @staticmethod
    def _key(idempotency_key: str | None) -> dict:
        return {"Idempotency-Key": idempotency_key} if idempotency_key else {}

    # -------------------------------------------------------------- service

    def health(self) -> dict:
        """``GET /healthz``: {"status": "ok", ...} (no token needed)."""
        return self._json("GET", "/healthz")

    def ready(self) -> bool:
        """``GET /readyz``: ledger, store, Ray and the dispatch loop all ready."""
        return self.http.get("/readyz").status_code == 200

    # -------------------------------------------------------------- objects and grippers

    def upload_object(
        self, mesh: bytes | str | Path, format: str | None = None, *, name: str | None = None, scale: float | None = None
    ) -> ObjectInfo:
        """``POST /v1/objects``: a mesh file's bytes (or a path; ``format`` then defaults to its suffix), in metres
        unless ``scale`` is given. Returns the object with its content-hash id (the same mesh: the same id)."""
        if format is None:
            if isinstance(mesh, (bytes, bytearray, memoryview)):
                raise ValueError(f"format: name the mesh format of the bytes ({', '.join(MESH_FORMATS)})")
            format = Path(mesh).suffix.lstrip(".").lower()
        params = drop_none({"format": format, "name": name, "scale": scale})
        return ObjectInfo.of(self._json("POST", "/v1/objects", params=params, content=read_body(mesh)))

    def get_object(self, object_id: str) -> ObjectInfo:
        return ObjectInfo.of(self._json("GET", f"/v1/objects/{object_id}"))

    def list_objects(self, *, limit: int = 50, offset: int = 0) -> list[ObjectInfo]:
        """``GET /v1/objects``: a page of the uploaded objects, newest first."""
        return [ObjectInfo.of(o) for o in self._json("GET", "/v1/objects", params={"limit": limit, "offset": offset})["objects"]]

    def object_mesh(self, object_id: str, format: str | None = None) -> bytes | dict:
        """``GET /v1/objects/{id}/mesh``: the processed solid as a mesh file (``stl``, ``obj``, ``glb``, ``ply``;
        metres), or with ``format=None`` the viewers' JSON {vertices, faces, bounds}."""
        r = self._call("GET", f"/v1/objects/{object_id}/mesh", params=drop_none({"format": format}))
        return r.json() if format is None else r.content

    def upload_gripper(self, file: bytes | str | Path, meshes: Mapping[str, bytes | str | Path] | None = None) -> GripperInfo:
        """``POST /v1/grippers``: a gripper file (YAML) and the meshes it names ({file name: bytes or path})."""
        body = read_body(file)
        if not meshes:
            return GripperInfo.of(self._json("POST", "/v1/grippers", content=body, headers={"Content-Type": "application/yaml"}))
        files = [("file", ("gripper.yaml", body, "application/yaml"))]
        files += [("meshes", (name, read_body(m), "application/octet-stream")) for name, m in meshes.items()]
        return GripperInfo.of(self._json("POST", "/v1/grippers", files=files))

    def list_grippers(self, *, limit: int = 100, offset: int = 0) -> list[GripperInfo]:
        d = self._json("GET", "/v1/grippers", params={"limit": limit, "offset": offset})
        return [GripperInfo.of(g) for g in d["grippers"]]

    def get_gripper(self, gripper_id: str) -> GripperInfo:
        return GripperInfo.of(self._json("GET", f"/v1/grippers/{gripper_id}"))

    # -------------------------------------------------------------- jobs

    @staticmethod
    def _job_body(object_id: str, step, so3_level, gripper, chunk_size, simulate, simulation, include_rejected, confirm) -> dict:
        grid = drop_none({"step": step, "so3_level": so3_level, "gripper": gripper})
        body: dict[str, Any] = {
            "object_id": object_id,
            "grid": grid,
            "simulate": simulate,
            "include_rejected": include_rejected,
            "confirm": confirm,
        }
        if chunk_size is not None:
            body["chunk_size"] = chunk_size
        if simulation is not None:
            body["simulation"] = simulation
        return body

    def submit_job(
        self,
        object_id: str,
        *,
        step: float | None = None,
        so3_level: int | None = None,
        gripper: str | None = None,
        chunk_size: int | None = None,
        simulate: bool = True,
        simulation: Mapping[str, Any] | None = None,
        include_rejected: bool = False,
        confirm: bool = False,
        idempotency_key: str | None = None,
    ) -> Job:
        """``POST /v1/jobs``: plan the grid (``step`` [m], SO(3) level, gripper; the service's defaults where None)
        into chunks and queue it. ``simulate=False`` filters only; ``simulation``: SimulationSpec fields."""
        body = self._job_body(object_id, step, so3_level, gripper, chunk_size, simulate, simulation, include_rejected, confirm)
        return Job.of(self._json("POST", "/v1/jobs", json=body, headers=self._key(idempotency_key)))

    def plan(
        self,
        object_id: str,
        *,
        step: float | None = None,
        so3_level: int | None = None,
        gripper: str | None = None,
        chunk_size: int | None = None,
        simulate: bool = True,
        simulation: Mapping[str, Any] | None = None,
        budget_s: float = 0.0,
    ) -> Plan:
        """``POST /v1/plans``: what :meth:`submit_job` with these arguments would start; with ``budget_s`` > 0 also
        estimates (feasible, held, CPU-seconds) from a sample filtered and simulated for real."""
        body = self._job_body(object_id, step, so3_level, gripper, chunk_size, simulate, simulation, False, False)
        return Plan.of(self._json("POST", "/v1/plans", json=body, params={"budget_s": budget_s}))

    def get_job(self, job_id: str) -> Job:
        return Job.of(self._json("GET", f"/v1/jobs/{job_id}"))

    def list_jobs(self, *, state: str | None = None, limit: int = 50, offset: int = 0) -> list[Job]:
        d = self._json("GET", "/v1/jobs", params=drop_none({"state": state, "limit": limit, "offset": offset}))
        return [Job.of(j) for j in d["jobs"]]

    def default_simulation(self) -> dict:
        """``GET /v1/simulation/default``: the SimulationSpec a job runs when its request names none."""
        return self._json("GET", "/v1/simulation/default")

    def job_grasps(self, job_id: str, *, limit: int = 500, successes_only: bool = True) -> dict:
        """``GET /v1/jobs/{id}/grasps``: the viewer's payload (positions [m], quaternions w,x,y,z, labels) of a subsample."""
        return self._json("GET", f"/v1/jobs/{job_id}/grasps", params={"limit": limit, "successes_only": successes_only})

    def select_grasps(self, job_id: str, robust_eps: float, *, format: str = "json", **options: Any) -> dict | bytes:
        """``POST /v1/jobs/{id}/selection``: k diverse robust grasps of a finished simulated job (``options``: gamma, n,
        k, support, omega). ``format="json"``: the chosen grasps; ``acronym``, ``parquet``, ``png``: that file's bytes."""
        r = self._call("POST", f"/v1/jobs/{job_id}/selection", params={"format": format}, json={"robust_eps": robust_eps, **options})
        return r.json() if format == "json" else r.content

    def cancel_job(self, job_id: str) -> Job:
        return Job.of(self._json("POST", f"/v1/jobs/{job_id}/cancel"))

    def results(self, job_id: str, *, page: int = 10_000) -> Manifest:
        """``GET /v1/jobs/{id}/results``, every page: the committed chunks so far."""
        first = self._json("GET", f"/v1/jobs/{job_id}/results", params={"limit": page, "offset": 0})
        chunks = list(first["chunks"])
        while len(chunks) < first["chunks_committed"]:
            more = self._json("GET", f"/v1/jobs/{job_id}/results", params={"limit": page, "offset": len(chunks)})["chunks"]
            if not more:
                break
            chunks += more
        return Manifest.of({**first, "chunks": chunks})

    def download_chunk(self, job_id: str, chunk: int) -> bytes:
        """One committed chunk's Parquet file."""
        return self._call("GET", f"/v1/jobs/{job_id}/chunks/{chunk}").content

    def download_results(self, job_id: str, dest: str | Path) -> list[Path]:
        """Every committed chunk of the job into ``dest`` (``chunk-00000000.parquet``, ...), each checked against the
        manifest's sha256; ``pyarrow.dataset.dataset(dest)`` reads them as one table. Returns the files."""
        dest = Path(dest)
        dest.mkdir(parents=True, exist_ok=True)
        out = []
        for c in self.results(job_id).chunks:
            data = self.download_chunk(job_id, c["chunk"])
            if hashlib.sha256(data).hexdigest() != c["sha256"]:
                raise ApiError(200, f"chunk {c['chunk']} of {job_id}: the download does not match the manifest's sha256")
            path = dest / f"chunk-{c['chunk']:08d}.parquet"
            tmp = path.with_name(f".{path.name}.part")
            tmp.write_bytes(data)
            tmp.replace(path)  # a reader never sees a partial file
            out.append(path)
        return out

    def export(
        self,
        job_id: str,
        format: str = "acronym",
        dest: str | Path | None = None,
        *,
        successes_only: bool = False,
        include_unsimulated: bool = False,
        max: int | None = None,
        seed: int = 0,
        flex_alias: bool = True,
    ) -> bytes | Path:
        """``GET /v1/jobs/{id}/export``: the job's grasps as ``acronym`` (.h5), ``graspgen`` (.json) or ``npz``;
        the bytes, or written to ``dest`` (returned)."""
        params = drop_none(
            {
                "format": format,
                "successes_only": successes_only,
                "include_unsimulated": include_unsimulated,
                "max": max,
                "seed": seed,
                "flex_alias": flex_alias,
            }
        )
        data = self._call("GET", f"/v1/jobs/{job_id}/export", params=params).content
        if dest is None:
            return data
        Path(dest).write_bytes(data)
        return Path(dest)

    # -------------------------------------------------------------- evaluations

    def submit_evaluation(
        self,
        reference_job_id: str,
        sampler: str,
        n: int,
        *,
        params: Mapping[str, float | str] | None = None,
        idempotency_key: str | None = None,
        **options: Any,
    ) -> Evaluation:
        """``POST /v1/evaluations``: sampler (uniform, zhou, approach, antipodal) with the paper's ``params``
        ('pi/6' texts allowed), ``n`` feasible samples, scored against the reference job. ``options``: the
        request's other fields (eps, robust, chunk_samples, seed, simulate, gripper, omega, missed_k, checkpoints)."""
        body = {"reference_job_id": reference_job_id, "sampler": sampler, "n": n, "params": dict(params or {}), **options}
        return Evaluation.of(self._json("POST", "/v1/evaluations", json=body, headers=self._key(idempotency_key)))

    def get_evaluation(self, evaluation_id: str) -> Evaluation:
        return Evaluation.of(self._json("GET", f"/v1/evaluations/{evaluation_id}"))

    def list_evaluations(self, *, state: str | None = None, limit: int = 50, offset: int = 0) -> list[Evaluation]:
        d = self._json("GET", "/v1/evaluations", params=drop_none({"state": state, "limit": limit, "offset": offset}))
        return [Evaluation.of(e) for e in d["evaluations"]]

    def cancel_evaluation(self, evaluation_id: str) -> Evaluation:
        return Evaluation.of(self._json("POST", f"/v1/evaluations/{evaluation_id}/cancel"))

    def evaluation_curves(self, evaluation_id: str) -> dict:
        """curves.json: coverage per ε vs samples and CPU-seconds, precision, robust coverage, missed grasps."""
        return self._json("GET", f"/v1/evaluations/{evaluation_id}/curves")

    def evaluation_grasps(self, evaluation_id: str, *, which: str | None = None, limit: int = 500) -> dict:
        """``GET /v1/evaluations/{id}/grasps``: the viewer's payload of the evaluation's samples or missed grasps."""
        return self._json("GET", f"/v1/evaluations/{evaluation_id}/grasps", params=drop_none({"which": which, "limit": limit}))

    def evaluation_file(self, evaluation_id: str, what: str) -> bytes:
        """``plot`` (PNG), ``missed`` (Parquet) or ``curves`` (JSON) bytes of a succeeded evaluation."""
        return self._call("GET", f"/v1/evaluations/{evaluation_id}/{what}").content

    # -------------------------------------------------------------- grasp sets and benchmarks

    def upload_grasp_set(
        self,
        data: bytes | str | Path,
        format: str | None = None,
        *,
        name: str | None = None,
        gripper: str | None = None,
        camera_to_object: Any = None,
    ) -> GraspSetInfo:
        """``POST /v1/grasp-sets``: a grasp file (formats: graspgrid.io.grasp_formats.FORMATS; None: detected by the
        service), its ``name`` (default: a path's file name), the gripper of the reference it will be scored
        against (the service's default gripper when None), and for camera-frame formats (Contact-GraspNet) the
        (4,4) ``camera_to_object`` [m]. A bad file raises :class:`Unprocessable` with ``field`` and ``row``."""
        if name is None and not isinstance(data, (bytes, bytearray, memoryview)):
            name = Path(data).name
        fields = drop_none({"format": format, "name": name, "gripper": gripper})
        body = read_body(data)
        if camera_to_object is None:  # the raw body, the fields as the query
            headers = {"Content-Type": "application/octet-stream"}
            return GraspSetInfo.of(self._json("POST", "/v1/grasp-sets", params=fields, content=body, headers=headers))
        fields["camera_to_object"] = json.dumps([[float(v) for v in row] for row in camera_to_object])
        files = {"file": (name or "grasps", body, "application/octet-stream")}
        return GraspSetInfo.of(self._json("POST", "/v1/grasp-sets", data=fields, files=files))

    def get_grasp_set(self, grasp_set_id: str) -> GraspSetInfo:
        return GraspSetInfo.of(self._json("GET", f"/v1/grasp-sets/{grasp_set_id}"))

    def list_grasp_sets(self, *, limit: int = 50, offset: int = 0) -> list[GraspSetInfo]:
        d = self._json("GET", "/v1/grasp-sets", params={"limit": limit, "offset": offset})
        return [GraspSetInfo.of(g) for g in d["grasp_sets"]]

    def score(self, reference_job: str, grasp_set_id: str, *, idempotency_key: str | None = None, **options: Any) -> Benchmark:
        """``POST /v1/benchmarks``: score an uploaded grasp set against a finished reference job (filter, simulate with
        the reference's spec, the paper's metrics). ``options``: the request's other fields (eps, robust, ...)."""
        body = {"reference_job": reference_job, "grasp_set": grasp_set_id, **options}
        return Benchmark.of(self._json("POST", "/v1/benchmarks", json=body, headers=self._key(idempotency_key)))

    def get_benchmark(self, benchmark_id: str) -> Benchmark:
        return Benchmark.of(self._json("GET", f"/v1/benchmarks/{benchmark_id}"))

    def list_benchmarks(self, *, reference_job: str | None = None, limit: int = 50, offset: int = 0) -> list[Benchmark]:
        d = self._json("GET", "/v1/benchmarks", params=drop_none({"reference_job": reference_job, "limit": limit, "offset": offset}))
        return [Benchmark.of(b) for b in d["benchmarks"]]

    def benchmark_score(self, benchmark_id: str) -> dict:
        """score.json of a succeeded benchmark: precision, feasible share, cov1 per ε, cov2, cov3, robust coverage, top-k."""
        return self._json("GET", f"/v1/benchmarks/{benchmark_id}/score")

    def benchmark_file(self, benchmark_id: str, what: str) -> bytes:
        """``plot`` (PNG), ``missed`` (Parquet) or ``score`` (JSON) bytes of a succeeded benchmark."""
        return self._call("GET", f"/v1/benchmarks/{benchmark_id}/{what}").content

    # -------------------------------------------------------------- waiting

    def status(self, task_id: str) -> Job | Evaluation | Benchmark:
        """The status of a job, evaluation or benchmark by id."""
        try:
            job = self.get_job(task_id)  # grid jobs, and benchmarks (whose spec says so)
        except NotFound:
            return self.get_evaluation(task_id)
        return self.get_benchmark(task_id) if (job.spec or {}).get("kind") == "benchmark" else job

    def wait(
        self,
        task: str | Job | Evaluation | Benchmark,
        *,
        timeout: float | None = None,
        poll: float = 1.0,
        progress: bool = True,
        raise_on_failure: bool = True,
    ) -> Job | Evaluation | Benchmark:
        """Poll until the job / evaluation / benchmark ends; a progress bar of its chunks (rich on a terminal, else
        plain lines on stderr; ``progress=False``: silent). Raises :class:`JobFailed` if it failed or was cancelled
        (unless ``raise_on_failure=False``), TimeoutError after ``timeout`` [s]; 503s and dropped connections
        are retried."""
        current = self.status(task) if isinstance(task, str) else task
        get: Callable[[str], Any] = {Job: self.get_job, Evaluation: self.get_evaluation, Benchmark: self.get_benchmark}[type(current)]
        deadline = None if timeout is None else time.monotonic() + timeout
        bar = WaitProgress(f"{type(current).__name__.lower()} {current.id[:12]}", progress)
        try:
            while True:
                bar.update(current)
                if current.finished:
                    break
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"{current.id} still {current.state} after {timeout} s")
                time.sleep(poll)
                try:
                    current = get(current.id)
                except (Unavailable, httpx.TransportError):
                    continue  # transient: the next poll retries
        finally:
            bar.close()
        if raise_on_failure and current.state != "succeeded":
            raise JobFailed(current)
        return current
