"""The durable job ledger (SQLite): the source of truth for objects, jobs and chunks.

Ray's own job and task status is never consulted to decide what is done: a chunk is
done when, and only when, its row here says ``committed``. Schema:

``objects``  object_id (content hash) · name · bounds (JSON, metres) · volume [m^3] · repaired
``jobs``     job_id · kind (``grid`` or ``evaluation``) · gated (the last chunk waits for all others) ·
             idempotency_key (unique) · request_hash · object_id · spec (JSON job spec) ·
             grid_hash · num_chunks · total_poses · next_chunk (dispatch cursor) · state ·
             cancel_requested · chunks_done · chunks_failed · poses_done · feasible · empty ·
             collision · simulated · sim_succeeded · rows · created/started/finished_at [unix s] · error ·
             manifest_at (when the job's manifest was written to the store)
``chunks``   (job_id, chunk) · state (running / pending / committed / failed) · submissions
             (times the controller dispatched it) · attempts (executions started, incl. Ray's
             own retries, as the worker counted them) · error · relpath · sha256 · bytes · rows ·
             manifest (JSON) · updated_at

Chunk rows are created lazily as the dispatch cursor ``next_chunk`` advances, so the
ledger (and the controller's memory) grows only with the chunks dispatched so far,
and in-memory state is bounded by the number in flight (a job created with an explicit
list of chunk numbers, a sampled job, has its rows inserted up front instead). Job counters are updated in
the same transaction as a chunk's commit, and only when the chunk was not already
committed: a chunk that runs twice (at-least-once delivery) is counted once, and
progress never goes backwards.

A *gated* job (an evaluation: sample chunks, then one final chunk that scores them) has
its last chunk claimed only once every other chunk is committed; if one of them fails,
the job fails without running the last chunk. A *sequential* job (``gated`` = :data:`SEQUENTIAL`,
a grasp job: batch k needs the labels of batches < k) has chunk k claimed only once chunks
0 … k−1 are committed; a committed chunk whose manifest says ``"final": true`` ends it there
(``num_chunks`` becomes k + 1: the job succeeds with what it found), and a failed chunk fails it.

One controller process owns a ledger at a time: a dispatcher opens it with
``Ledger(path, owner=True)``, which takes an exclusive ``flock`` on ``<path>.lock`` (holding
the owner's pid) for as long as the ledger is open, and a second owner is refused with
:class:`~graspgrid.errors.LedgerLockedError`. The kernel drops the lock when the process
dies, so a killed controller never blocks the next one. Readers (``owner=False``) take no
lock. On start the owner calls :meth:`recover`, which turns chunks left ``running`` by a
dead controller back into ``pending``.

Rows come back as the frozen dataclasses of :mod:`scheduler.ledger_rows` (:class:`JobRow`,
:class:`ChunkRow`, ...), read by attribute.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
import uuid
from contextlib import contextmanager

from graspgrid.errors import RetryableError

from .ledger_lock import LedgerLock
from .ledger_rows import AttemptStats, ChunkErrorRow, ChunkRow, ChunkSummary, JobRow

ACTIVE = ("queued", "running")
SEQUENTIAL = 2  # jobs.gated value of a sequential job (1: gated, 0: neither)
TERMINAL = ("succeeded", "failed", "cancelled")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS objects (
  object_id TEXT PRIMARY KEY, name TEXT NOT NULL, bounds TEXT NOT NULL, volume REAL NOT NULL,
  repaired INTEGER NOT NULL, created_at REAL NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
  job_id TEXT PRIMARY KEY, idempotency_key TEXT UNIQUE, request_hash TEXT,
  object_id TEXT NOT NULL, spec TEXT NOT NULL, grid_hash TEXT NOT NULL,
  num_chunks INTEGER NOT NULL, total_poses INTEGER NOT NULL, next_chunk INTEGER NOT NULL DEFAULT 0,
  state TEXT NOT NULL, cancel_requested INTEGER NOT NULL DEFAULT 0,
  chunks_done INTEGER NOT NULL DEFAULT 0, chunks_failed INTEGER NOT NULL DEFAULT 0,
  poses_done INTEGER NOT NULL DEFAULT 0, feasible INTEGER NOT NULL DEFAULT 0, empty INTEGER NOT NULL DEFAULT 0,
  collision INTEGER NOT NULL DEFAULT 0, simulated INTEGER NOT NULL DEFAULT 0,
  sim_succeeded INTEGER NOT NULL DEFAULT 0, rows INTEGER NOT NULL DEFAULT 0,
  created_at REAL NOT NULL, started_at REAL, finished_at REAL, error TEXT, manifest_at REAL,
  kind TEXT NOT NULL DEFAULT 'grid', gated INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS chunks (
  job_id TEXT NOT NULL, chunk INTEGER NOT NULL, state TEXT NOT NULL,
  submissions INTEGER NOT NULL DEFAULT 0, attempts INTEGER NOT NULL DEFAULT 0, error TEXT,
  relpath TEXT, sha256 TEXT, bytes INTEGER, rows INTEGER, manifest TEXT, updated_at REAL NOT NULL,
  PRIMARY KEY (job_id, chunk)) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS chunks_by_state ON chunks (job_id, state, chunk);
CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs (state, created_at);
"""
_ADDED_JOB_COLUMNS = (("kind", "TEXT NOT NULL DEFAULT 'grid'"), ("gated", "INTEGER NOT NULL DEFAULT 0"))


class ActiveJobLimitError(RetryableError):
    """As many jobs as allowed are queued or running; submit again once one has finished."""

    def __init__(self, active: int, limit: int):
        super().__init__(f"{active} jobs are queued or running, the most this ledger accepts at once ({limit})")
        self.active, self.limit = active, limit


class Ledger:
    """Thread-safe access to one SQLite ledger file (``":memory:"`` for a throwaway one).

    ``owner=True`` (a dispatcher: the controller, ``graspgrid run`` / ``evaluate``) takes the
    ledger's :class:`LedgerLock` first and raises :class:`~graspgrid.errors.LedgerLockedError`
    while another process holds it; readers leave ``owner`` False.
    """

    def __init__(self, path: str, *, owner: bool = False):
        self.path = str(path)
        self._owner_lock = LedgerLock(self.path).acquire() if owner and self.path != ":memory:" else None
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30)
            self._db.row_factory = sqlite3.Row
            self._lock = threading.RLock()
            with self._lock:
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute("PRAGMA synchronous=FULL")
                self._db.executescript(_SCHEMA)
                cols = {r[1] for r in self._db.execute("PRAGMA table_info(jobs)")}
                for name, decl in _ADDED_JOB_COLUMNS:  # ledgers written before these columns existed
                    if name not in cols:
                        self._db.execute(f"ALTER TABLE jobs ADD COLUMN {name} {decl}")
                # after the columns exist: the job lists page by kind, newest first
                self._db.execute("CREATE INDEX IF NOT EXISTS jobs_by_kind ON jobs (kind, created_at DESC, job_id)")
        except BaseException:
            if self._owner_lock is not None:
                self._owner_lock.release()
            raise
        # Reads take a connection from a pool (one per concurrent reader, so at most as many as threads
        # read at once): in WAL mode they see the last commit without waiting for the writer's lock,
        # held through a commit's fsync, so status polls stay prompt while chunks commit. A ":memory:"
        # ledger has one database per connection: it reads on the writer.
        self._idle_readers: list[sqlite3.Connection] = []
        self._reader_list: list[sqlite3.Connection] = []

    def close(self) -> None:
        with self._lock:
            for r in self._reader_list:
                r.close()
            self._reader_list.clear()
            self._idle_readers.clear()
            self._db.close()
            if self._owner_lock is not None:
                self._owner_lock.release()

    def _tx(self):
        return _Tx(self)

    @contextmanager
    def _reading(self):
        """``with self._reading() as db``: a pooled read-only connection (the writer's for ":memory:")."""
        if self.path == ":memory:":
            with self._lock:
                yield self._db
            return
        try:
            db = self._idle_readers.pop()  # list.pop/append are atomic: no lock needed
        except IndexError:
            db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30)
            db.row_factory = sqlite3.Row
            db.execute("PRAGMA query_only=1")
            with self._lock:
                self._reader_list.append(db)
        try:
            yield db
        finally:
            self._idle_readers.append(db)

    def ping(self) -> bool:
        with self._lock:
            return self._db.execute("SELECT 1").fetchone()[0] == 1

    # ------------------------------------------------------------------ objects

    def add_object(self, object_id: str, name: str, bounds: list, volume: float, repaired: bool) -> dict:
        with self._tx() as db:
            db.execute(
                "INSERT OR IGNORE INTO objects VALUES (?,?,?,?,?,?)",
                (object_id, name, json.dumps(bounds), volume, int(repaired), time.time()),
            )
        return self.get_object(object_id)

    def get_object(self, object_id: str) -> dict | None:
        with self._reading() as db:
            r = db.execute("SELECT * FROM objects WHERE object_id=?", (object_id,)).fetchone()
        if r is None:
            return None
        d = dict(r)
        d["bounds"] = json.loads(d["bounds"])
        d["repaired"] = bool(d["repaired"])
        return d

    def list_objects(self, *, limit: int = 50, offset: int = 0) -> tuple[list[dict], int]:
        """A page of objects, newest first (as :meth:`get_object` returns them), and how many there are in all."""
        with self._reading() as db:
            rows = db.execute("SELECT * FROM objects ORDER BY created_at DESC, object_id LIMIT ? OFFSET ?", (limit, offset)).fetchall()
            total = db.execute("SELECT count(*) FROM objects").fetchone()[0]
        out = []
        for r in rows:
            d = dict(r)
            d["bounds"] = json.loads(d["bounds"])
            d["repaired"] = bool(d["repaired"])
            out.append(d)
        return out, int(total)

    # ------------------------------------------------------------------ jobs

    def create_job(
        self,
        *,
        object_id: str,
        spec: dict,
        grid_hash: str,
        num_chunks: int,
        total_poses: int,
        idempotency_key: str | None = None,
        request_hash: str | None = None,
        kind: str = "grid",
        gated: bool = False,
        max_active: int | None = None,
        chunks: list[int] | None = None,
        sequential: bool = False,
    ) -> tuple[JobRow, bool]:
        """Insert a queued job; with an idempotency key already used, return that job and False.

        ``max_active``: refuse (:class:`ActiveJobLimitError`) while that many jobs are queued or
        running; checked in the insert's transaction, so concurrent submissions cannot overshoot it.
        ``chunks``: run only these chunk numbers (a sampled job, :func:`scheduler.jobs.submit_job`'s
        ``chunk_subset``; ``num_chunks`` and ``total_poses`` are then the subset's). Their rows are inserted
        ``pending`` and the dispatch cursor starts at ``num_chunks``, so it adds none of its own.
        ``sequential``: chunk k is dispatched only after chunks < k are committed (module docstring).
        """
        if chunks is not None and (len(set(chunks)) != num_chunks or gated or sequential):
            raise ValueError(f"chunks must be {num_chunks} distinct chunk numbers of an ungated job, got {len(set(chunks))}")
        with self._tx() as db:
            if idempotency_key is not None:
                r = db.execute("SELECT job_id FROM jobs WHERE idempotency_key=?", (idempotency_key,)).fetchone()
                if r is not None:
                    return self.get_job(r[0]), False
            if max_active is not None:
                active = db.execute(f"SELECT count(*) FROM jobs WHERE state IN {ACTIVE}").fetchone()[0]
                if active >= max_active:
                    raise ActiveJobLimitError(active, max_active)
            job_id = uuid.uuid4().hex
            state = "queued" if num_chunks > 0 else "succeeded"
            now = time.time()
            db.execute(
                "INSERT INTO jobs (job_id, idempotency_key, request_hash, object_id, spec, grid_hash, num_chunks,"
                " total_poses, state, created_at, finished_at, kind, gated) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    job_id,
                    idempotency_key,
                    request_hash,
                    object_id,
                    json.dumps(spec, sort_keys=True),
                    grid_hash,
                    num_chunks,
                    total_poses,
                    state,
                    now,
                    None if num_chunks else now,
                    kind,
                    SEQUENTIAL if sequential else int(gated),
                ),
            )
            if chunks is not None:
                db.execute("UPDATE jobs SET next_chunk=? WHERE job_id=?", (num_chunks, job_id))
                db.executemany(
                    "INSERT INTO chunks (job_id, chunk, state, updated_at) VALUES (?,?,'pending',?)",
                    [(job_id, int(k), now) for k in chunks],
                )
        return self.get_job(job_id), True

    def get_job(self, job_id: str) -> JobRow | None:
        with self._reading() as db:
            r = db.execute("SELECT * FROM jobs WHERE job_id=?", (job_id,)).fetchone()
        return JobRow.from_sql(r) if r else None

    def list_jobs_by_key(self, idempotency_key: str) -> list[JobRow]:
        with self._reading() as db:
            return [JobRow.from_sql(r) for r in db.execute("SELECT * FROM jobs WHERE idempotency_key=?", (idempotency_key,))]

    def count_active(self) -> int:
        """Jobs (grid and evaluation) queued or running."""
        with self._reading() as db:
            return db.execute(f"SELECT count(*) FROM jobs WHERE state IN {ACTIVE}").fetchone()[0]

    def list_jobs(self, *, limit: int = 50, offset: int = 0, state: str | None = None, kind: str | None = None) -> list[JobRow]:
        where, args = [], []
        if state:
            where, args = where + ["state=?"], args + [state]
        if kind:
            where, args = where + ["kind=?"], args + [kind]
        q = "SELECT * FROM jobs" + (" WHERE " + " AND ".join(where) if where else "")
        q += " ORDER BY created_at DESC, job_id LIMIT ? OFFSET ?"
        with self._reading() as db:
            return [JobRow.from_sql(r) for r in db.execute(q, [*args, limit, offset])]

    def job_errors(self, job_id: str, limit: int = 20) -> list[ChunkErrorRow]:
        """The job's chunks that recorded an error, failed ones first, then by chunk number."""
        return list(self.chunk_summaries([job_id], errors_limit=limit)[job_id].errors)

    def attempt_stats(self, job_id: str) -> AttemptStats:
        return self.chunk_summaries([job_id], errors_limit=0)[job_id].attempts

    def chunk_summaries(self, job_ids: list[str], *, errors_limit: int = 20) -> dict[str, ChunkSummary]:
        """Attempt counts and up to ``errors_limit`` chunk errors of each job, in two queries for all of them."""
        ids = list(dict.fromkeys(job_ids))
        if not ids:
            return {}
        marks = ",".join("?" * len(ids))
        with self._reading() as db:
            stats = db.execute(
                "SELECT job_id, SUM(attempts), SUM(submissions), MAX(attempts), SUM(attempts>1) FROM chunks"
                f" WHERE job_id IN ({marks}) GROUP BY job_id",
                ids,
            ).fetchall()
            errors = (
                []
                if errors_limit <= 0
                else db.execute(
                    "SELECT job_id, chunk, state, attempts, error FROM (SELECT job_id, chunk, state, attempts, error,"
                    " ROW_NUMBER() OVER (PARTITION BY job_id ORDER BY state='failed' DESC, chunk) AS n FROM chunks"
                    f" WHERE job_id IN ({marks}) AND error IS NOT NULL) WHERE n <= ? ORDER BY job_id, n",
                    [*ids, errors_limit],
                ).fetchall()
            )
        attempts = {r[0]: AttemptStats(*r[1:]) for r in stats}
        errs: dict[str, list[ChunkErrorRow]] = {}
        for r in errors:
            errs.setdefault(r[0], []).append(ChunkErrorRow(*r[1:]))
        return {j: ChunkSummary(attempts.get(j, AttemptStats()), tuple(errs.get(j, ()))) for j in ids}

    def unpublished(self, limit: int = 100) -> list[str]:
        """Ids of finished jobs whose manifest has not been written yet."""
        with self._lock:
            return [
                r[0]
                for r in self._db.execute(f"SELECT job_id FROM jobs WHERE state IN {TERMINAL} AND manifest_at IS NULL LIMIT ?", (limit,))
            ]

    def mark_published(self, job_id: str) -> None:
        with self._tx() as db:
            db.execute("UPDATE jobs SET manifest_at=? WHERE job_id=?", (time.time(), job_id))

    def request_cancel(self, job_id: str) -> JobRow | None:
        """Cancel a queued or running job (its row after); a finished job is left exactly as it is."""
        with self._tx() as db:
            db.execute(f"UPDATE jobs SET cancel_requested=1 WHERE job_id=? AND state IN {ACTIVE}", (job_id,))
            db.execute(f"UPDATE jobs SET state='cancelled', finished_at=? WHERE job_id=? AND state IN {ACTIVE}", (time.time(), job_id))
        return self.get_job(job_id)

    # ------------------------------------------------------------------ dispatch

    def recover(self) -> int:
        """After a controller restart: chunks it had in flight go back to pending. Returns how many."""
        with self._tx() as db:
            return db.execute("UPDATE chunks SET state='pending', updated_at=? WHERE state='running'", (time.time(),)).rowcount

    def claim(self, n: int) -> list[tuple[str, int, dict]]:
        """Mark up to ``n`` chunks running and return them as (job id, chunk, job spec), oldest job first."""
        out: list[tuple[str, int, dict]] = []
        if n <= 0:
            return out
        now = time.time()
        with self._tx() as db:
            jobs = db.execute(
                f"SELECT job_id, spec, next_chunk, num_chunks, state, gated, chunks_done FROM jobs WHERE state IN {ACTIVE}"
                " AND cancel_requested=0 ORDER BY created_at, job_id"
            ).fetchall()
            for j in jobs:
                if len(out) >= n:
                    break
                spec = json.loads(j["spec"])
                want = n - len(out)
                ks = [
                    r[0]
                    for r in db.execute(
                        "SELECT chunk FROM chunks WHERE job_id=? AND state='pending' ORDER BY chunk LIMIT ?", (j["job_id"], want)
                    )
                ]
                for k in ks:
                    db.execute(
                        "UPDATE chunks SET state='running', submissions=submissions+1, updated_at=? WHERE job_id=? AND chunk=?",
                        (now, j["job_id"], k),
                    )
                start = j["next_chunk"]
                last = j["num_chunks"]
                if j["gated"] == SEQUENTIAL:  # one chunk at a time, after the previous one is committed
                    last = min(last, start + 1) if start == j["chunks_done"] else start
                elif j["gated"] and j["chunks_done"] < j["num_chunks"] - 1:
                    last -= 1  # the final chunk waits until every other chunk is committed
                stop = max(start, min(last, start + want - len(ks)))
                db.executemany(
                    "INSERT INTO chunks (job_id, chunk, state, submissions, updated_at) VALUES (?,?,'running',1,?)",
                    [(j["job_id"], k, now) for k in range(start, stop)],
                )
                if stop > start:
                    db.execute("UPDATE jobs SET next_chunk=? WHERE job_id=?", (stop, j["job_id"]))
                ks += list(range(start, stop))
                if ks and j["state"] == "queued":
                    db.execute("UPDATE jobs SET state='running', started_at=COALESCE(started_at, ?) WHERE job_id=?", (now, j["job_id"]))
                out += [(j["job_id"], k, spec) for k in ks]
        return out

    def commit_chunk(self, job_id: str, k: int, m: dict) -> bool:
        """Record chunk ``k`` as committed with its manifest entry ``m``; False if it already was."""
        counts = m.get("counts", {})
        with self._tx() as db:
            cur = db.execute(
                "UPDATE chunks SET state='committed', attempts=MAX(attempts, ?), error=NULL, relpath=?, sha256=?,"
                " bytes=?, rows=?, manifest=?, updated_at=? WHERE job_id=? AND chunk=? AND state!='committed'",
                (
                    int(m.get("attempt", 1)),
                    m["relpath"],
                    m["sha256"],
                    m["bytes"],
                    m["rows"],
                    json.dumps(m, sort_keys=True),
                    time.time(),
                    job_id,
                    k,
                ),
            )
            if cur.rowcount != 1:
                return False
            db.execute(
                "UPDATE jobs SET chunks_done=chunks_done+1, poses_done=poses_done+?, feasible=feasible+?,"
                " empty=empty+?, collision=collision+?, simulated=simulated+?, sim_succeeded=sim_succeeded+?,"
                " rows=rows+? WHERE job_id=?",
                (
                    m["poses"],
                    counts.get("feasible", 0),
                    counts.get("empty", 0),
                    counts.get("collision", 0),
                    m.get("simulated", 0),
                    m.get("sim_succeeded", 0),
                    m["rows"],
                    job_id,
                ),
            )
            if m.get("final"):  # a sequential job's last batch: the job ends with this chunk
                db.execute("UPDATE jobs SET num_chunks=MIN(num_chunks, ?) WHERE job_id=? AND gated=?", (int(k) + 1, job_id, SEQUENTIAL))
            self._maybe_finish(db, job_id)
        return True

    def fail_chunk(self, job_id: str, k: int, error: str, *, retry: bool, max_submissions: int, attempts: int = 0) -> str:
        """A chunk's execution failed. Requeue it (``retry`` and submissions left) or fail it; returns the new state."""
        with self._tx() as db:
            r = db.execute("SELECT state, submissions FROM chunks WHERE job_id=? AND chunk=?", (job_id, k)).fetchone()
            if r is None or r["state"] in ("committed", "failed"):
                return r["state"] if r else "missing"
            new = "pending" if retry and r["submissions"] < max_submissions else "failed"
            db.execute(
                "UPDATE chunks SET state=?, error=?, attempts=MAX(attempts, ?, submissions), updated_at=? WHERE job_id=? AND chunk=?",
                (new, error[:2000], attempts, time.time(), job_id, k),
            )
            if new == "failed":
                db.execute("UPDATE jobs SET chunks_failed=chunks_failed+1 WHERE job_id=?", (job_id,))
                self._maybe_finish(db, job_id)
        return new

    def _maybe_finish(self, db, job_id: str) -> None:
        j = db.execute("SELECT num_chunks, chunks_done, chunks_failed, state, gated FROM jobs WHERE job_id=?", (job_id,)).fetchone()
        settled = j["chunks_done"] + j["chunks_failed"]
        # a gated job's final chunk never runs once another chunk has failed
        blocked = j["gated"] and j["chunks_failed"] > 0 and (settled >= j["num_chunks"] - 1 or j["gated"] == SEQUENTIAL)
        if j["state"] in ACTIVE and (settled >= j["num_chunks"] or blocked):
            state = "succeeded" if j["chunks_failed"] == 0 else "failed"
            err = None if state == "succeeded" else f"{j['chunks_failed']} of {j['num_chunks']} chunks failed"
            if blocked and settled < j["num_chunks"]:
                err += " (the later batches did not run)" if j["gated"] == SEQUENTIAL else " (the final chunk did not run)"
            db.execute("UPDATE jobs SET state=?, finished_at=?, error=? WHERE job_id=?", (state, time.time(), err, job_id))

    # ------------------------------------------------------------------ results

    def chunk(self, job_id: str, k: int) -> ChunkRow | None:
        with self._reading() as db:
            r = db.execute("SELECT * FROM chunks WHERE job_id=? AND chunk=?", (job_id, k)).fetchone()
        return ChunkRow.from_sql(r) if r else None

    def committed(self, job_id: str, *, limit: int | None = None, offset: int = 0) -> list[dict]:
        """Manifest entries of committed chunks, by chunk number."""
        q = "SELECT manifest FROM chunks WHERE job_id=? AND state='committed' ORDER BY chunk LIMIT ? OFFSET ?"
        with self._reading() as db:
            rows = db.execute(q, (job_id, -1 if limit is None else limit, offset)).fetchall()
        return [json.loads(r[0]) for r in rows]

    def committed_by_job(self, job_ids: list[str]) -> dict[str, list[dict]]:
        """:meth:`committed` of several jobs in one query (for listing evaluations, whose chunks are few)."""
        ids = list(dict.fromkeys(job_ids))
        out: dict[str, list[dict]] = {j: [] for j in ids}
        if not ids:
            return out
        q = f"SELECT job_id, manifest FROM chunks WHERE job_id IN ({','.join('?' * len(ids))}) AND state='committed' ORDER BY job_id, chunk"
        with self._reading() as db:
            rows = db.execute(q, ids).fetchall()
        for r in rows:
            out[r[0]].append(json.loads(r[1]))
        return out


class _Tx:
    def __init__(self, ledger: Ledger):
        self.ledger = ledger

    def __enter__(self):
        self.ledger._lock.acquire()
        self.ledger._db.execute("BEGIN IMMEDIATE")
        return self.ledger._db

    def __exit__(self, exc_type, exc, tb):
        try:
            self.ledger._db.execute("COMMIT" if exc_type is None else "ROLLBACK")
        finally:
            self.ledger._lock.release()
        return False
