"""The evaluation spec: every input that decides a sampler evaluation's result, in one place.

An :class:`EvaluationSpec` says what to compute against a dense reference: the sampler
and its parameters (the paper's names, canonical: angles in rad, lengths in m), the
budget ``n`` of feasible samples drawn in chunks of ``chunk_samples`` (chunk k from
random stream ``SeedSequence([seed, k])``), the cov1 radii ``eps``, the robust set
``robust = {eps, gamma}``, how many missed grasps and curve checkpoints, whether the
samples are simulated, the gripper, and ρ's weight ``omega`` [rad/m]. Its :meth:`~EvaluationSpec.content_hash` names
the evaluation: the in-process :func:`graspgrid.scoring.evaluation.evaluate_sampler` and the
distributed job compute the same curves from the same spec and reference.

An :class:`EvaluationJobSpec` binds a spec to a finished reference grid job; it is what
the job ledger stores for an evaluation job (:data:`EVAL_JOB_VERSION`; a stored spec
without a version is the flat form of version 1, read by
:meth:`EvaluationJobSpec.from_dict` too).

ε and robust ε are ρ distances in rad, under the spec's ω (:mod:`graspgrid.scoring.metrics`).
A spec without ``eps`` (None) takes its radii from the reference it is bound to:
:meth:`EvaluationSpec.with_reference_eps` resolves them to 1× and 2× the reference's
resolution (:func:`graspgrid.scoring.evaluation.default_eps`), so a stored job spec always names
its radii. Two display fields are stored but not hashed: ``eps_source`` (how the radii
were chosen) and ``param_labels`` (the parameters as the user wrote them, e.g. 'pi/6').

Stored forms (:data:`EVAL_SPEC_VERSION`): version 2 carries ``omega``; version 1 has no
such field and means ω = :data:`~graspgrid.scoring.metrics.OMEGA_GRASPGRID_V1` (π/180 rad per
mm), the weight every evaluation had before ω became a field. A spec with that ω is
written in the version-1 form, so stored evaluations read back as the same spec with the
content hash they always had; any other ω (the default is the paper's literal reading,
:data:`~graspgrid.scoring.metrics.OMEGA_PAPER`) is written as version 2.
"""

from __future__ import annotations

import hashlib
import json
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace

from graspgrid import validate
from graspgrid.errors import ChunkRangeError, SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.grippers.description import DEFAULT_GRIPPER, GripperDescription
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver, gripper_ref_hash
from graspgrid.scoring.metrics import OMEGA, OMEGA_GRASPGRID_V1, omega_value, to_mm_deg
from graspgrid.simulation.spec import SimulationSpec, build_sim_spec

EVAL_SPEC_VERSION = 2  # version 1: no omega field, omega = OMEGA_GRASPGRID_V1
EVAL_JOB_VERSION = 2  # version 1: the flat job spec (sampler, params, ... next to object_id, grid)
MAX_SAMPLES = 10_000_000
MAX_CHUNK_SAMPLES = 1_000_000
MAX_EPS = 16  # cov1 radii per evaluation
MAX_RADIUS = 10.0  # rad of ρ, exclusive
MAX_MISSED = 10_000
MAX_CHECKPOINTS = 100
MAX_SEED = 2**63 - 1


class FrozenParams(dict):
    """A read-only dict of sampler parameters (JSON-able and picklable like a dict)."""

    def _read_only(self, *args, **kwargs):
        raise TypeError("an EvaluationSpec's params are read-only; use dataclasses.replace")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _read_only

    def __reduce__(self):
        return (FrozenParams, (dict(self),))


DEFAULT_EPS_MULTIPLES = (1.0, 2.0)  # default cov1 radii, in units of the reference's resolution


def reference_resolution(step: float, so3_level: int, omega: float = OMEGA) -> float:
    """ρ [rad] of one cell of a grid reference: ω·step + half the SO(3) level's nominal angle (60°/2^L)/2.

    The ρ between a grid pose and a neighbour one lattice step [m] and one orientation
    step of level L away (the arccos term is half the rotation angle). A cov1 radius
    below it asks whether samples land near the lattice points rather than in the cells.
    """
    from graspgrid.geometry.so3 import nominal_resolution

    return float(omega) * float(step) + nominal_resolution(int(so3_level)) / 2.0


def default_eps(step: float, so3_level: int, omega: float = OMEGA) -> tuple[tuple[float, ...], str]:
    """The cov1 radii of an evaluation that names none: 1× and 2× :func:`reference_resolution`, with their source.

    Returns (radii [rad], a one-line statement of how they were derived, for outputs).
    """
    r = reference_resolution(step, so3_level, omega)
    eps = tuple(m * r for m in DEFAULT_EPS_MULTIPLES)
    source = (
        f"reference resolution ({', '.join(f'{m:g}x' for m in DEFAULT_EPS_MULTIPLES)} of "
        f"omega*step + (60deg/2^L)/2 = {r:.6g} rad = {float(to_mm_deg(r, omega)):.4g} mm-deg; "
        f"step {float(step) * 1e3:g} mm, so3_level {int(so3_level)})"
    )
    return eps, source


@dataclass(frozen=True)
class RobustSpec:
    """The robust set robust_{ε,γ}(R): reference grasps whose robustness at radius ``eps`` is ≥ ``gamma``.

    eps : robustness radius ε [rad of ρ], in [0, 10).
    gamma : threshold γ on the share of robust neighbours, in [0, 1].
    """

    eps: float
    gamma: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "eps", validate.number("robust.eps", self.eps, 0.0, MAX_RADIUS, hi_open=True))
        object.__setattr__(self, "gamma", validate.number("robust.gamma", self.gamma, 0.0, 1.0))

    def to_dict(self) -> dict:
        return {"eps": self.eps, "gamma": self.gamma}

    @classmethod
    def from_dict(cls, d) -> RobustSpec:
        if isinstance(d, RobustSpec):
            return d
        if not isinstance(d, Mapping):
            raise SpecError(f"robust must be an object {{eps, gamma}}, got {d!r}")
        unknown = sorted(set(d) - {"eps", "gamma"})
        if unknown:
            raise SpecError(f"robust has unknown fields {unknown}; it takes eps and gamma")
        if "eps" not in d:
            raise SpecError("robust.eps is required (the robustness radius ε in rad)")
        return cls(eps=d["eps"], gamma=d.get("gamma", 0.5))


@dataclass(frozen=True)
class EvaluationSpec:
    """What an evaluation of one sampler computes (units: rad of ρ, m; see the module docstring).

    sampler : uniform | zhou | approach | antipodal.
    n : budget of feasible samples, in [1, 10,000,000].
    params : sampler parameters by the paper's names (alpha, beta [rad], s_min, spacing [m],
        qmc); text values such as 'pi/6' are parsed, numbers become floats. Canonical (every
        parameter, checked against the object) after :meth:`with_canonical_params`.
    chunk_samples : feasible samples per chunk (one task of the distributed job).
    seed : chunk k draws from random stream SeedSequence([seed, k]).
    eps : cov1 radii ε [rad], 1 to 16 of them, each in [0, 10); None: derived from the
        reference when bound to it (:meth:`with_reference_eps`).
    robust : the robust set to also score against, or None.
    missed_k : how many reference grasps farthest from the samples to list.
    checkpoints : how many log-spaced sample counts the curves are evaluated at.
    simulate : label the samples in MuJoCo; None = as the reference (simulate when it was).
    gripper : the gripper: a built-in name or an uploaded gripper's id (found by a
        :class:`~graspgrid.grippers.resolver.GripperResolver`).
    gripper_hash : its content hash; empty: filled in from the reference, given: must match it.
    omega : ρ's weight ω [rad/m] (or a reading's name, ``paper`` / ``graspgrid-v1``,
        :func:`graspgrid.scoring.metrics.omega_value`); default the paper's literal reading.
    eps_source : how ``eps`` was chosen, when derived (display only, not hashed).
    param_labels : the text parameter values as given ('pi/6'), kept for titles and
        legends while ``params`` holds the floats (display only, not hashed).
    """

    sampler: str
    n: int
    params: Mapping = field(default_factory=dict)
    chunk_samples: int = 1000
    seed: int = 0
    eps: tuple[float, ...] | None = None
    robust: RobustSpec | None = None
    missed_k: int = 20
    checkpoints: int = 12
    simulate: bool | None = None
    gripper: str = DEFAULT_GRIPPER
    omega: float = OMEGA
    gripper_hash: str = ""
    eps_source: str | None = field(default=None, compare=False)  # display fields: not compared, not hashed
    param_labels: Mapping = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        from graspgrid.samplers import sampler_params

        if not isinstance(self.sampler, str):
            raise SpecError(f"sampler must be a name, got {self.sampler!r}")
        if not isinstance(self.params, Mapping):
            raise SpecError(f"params must be an object of parameter values, got {self.params!r}")
        raw = dict(self.params)
        parsed = sampler_params(self.sampler, raw)
        object.__setattr__(self, "params", FrozenParams(parsed))
        object.__setattr__(self, "param_labels", FrozenParams(_param_labels(self.sampler, self.param_labels, raw, parsed)))
        for name, lo, hi in (
            ("n", 1, MAX_SAMPLES),
            ("chunk_samples", 1, MAX_CHUNK_SAMPLES),
            ("seed", 0, MAX_SEED),
            ("missed_k", 0, MAX_MISSED),
            ("checkpoints", 1, MAX_CHECKPOINTS),
        ):
            label = "n (feasible samples)" if name == "n" else name
            object.__setattr__(self, name, validate.integer(label, getattr(self, name), lo, hi))
        object.__setattr__(self, "eps", None if self.eps is None else _radii(self.eps))
        if self.eps_source is not None and not isinstance(self.eps_source, str):
            raise SpecError(f"eps_source must be text, got {self.eps_source!r}")
        if self.robust is not None:
            object.__setattr__(self, "robust", RobustSpec.from_dict(self.robust))
        if self.simulate is not None and not isinstance(self.simulate, bool):
            raise SpecError(f"simulate must be true, false or null, got {self.simulate!r}")
        if not isinstance(self.gripper, str):
            raise SpecError(f"gripper must be a name, got {self.gripper!r}")
        object.__setattr__(self, "gripper_hash", gripper_ref_hash(self.gripper, self.gripper_hash))  # SpecError naming the known grippers
        object.__setattr__(self, "omega", omega_value(self.omega))

    def __hash__(self) -> int:  # params is a (read-only) dict, so hash the canonical form
        return hash(self.content_hash())

    # ------------------------------------------------------------------ derived

    @property
    def num_sample_chunks(self) -> int:
        return -(-self.n // self.chunk_samples)

    def samples_in_chunk(self, k: int) -> int:
        """Feasible samples of chunk ``k`` (the last chunk may be smaller); ChunkRangeError outside."""
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < self.num_sample_chunks:
            raise ChunkRangeError(f"sample chunk must be an integer in [0, {self.num_sample_chunks}), got {k!r}")
        return min(self.chunk_samples, self.n - k * self.chunk_samples)

    def gripper_description(self, grippers: GripperResolver = BUILTIN_GRIPPERS) -> GripperDescription:
        """The gripper's description from ``grippers`` (default: the built-ins only), checked against ``gripper_hash``."""
        return grippers.resolve(self.gripper, self.gripper_hash)

    def with_reference_eps(self, grid: GridSpec) -> EvaluationSpec:
        """The spec with explicit radii: unchanged if it names ``eps``, else :func:`~graspgrid.scoring.evaluation.default_eps` of ``grid``."""
        if self.eps is not None:
            return self
        eps, source = default_eps(grid.step, grid.so3_level, self.omega)
        return replace(self, eps=eps, eps_source=source)

    def with_canonical_params(self, obj, grippers: GripperResolver = BUILTIN_GRIPPERS) -> EvaluationSpec:
        """The spec with the sampler's canonical parameters on ``obj`` (every parameter, ranges checked).

        Builds the sampler once; SpecError for a value out of its range (e.g. alpha > pi/2).
        """
        from graspgrid.samplers import make_sampler

        sampler = make_sampler(self.sampler, obj, self.gripper_description(grippers), seed=0, params=self.params)
        return replace(self, params=sampler.params)

    # --------------------------------------------------------------- identity

    def to_dict(self) -> dict:
        """The stored form: version 1 (no omega) for ω = graspgrid-v1, else version 2 (see the module docstring)."""
        d = {
            "version": 1 if self.omega == OMEGA_GRASPGRID_V1 else EVAL_SPEC_VERSION,
            "sampler": self.sampler,
            "params": dict(self.params),
            "n": self.n,
            "chunk_samples": self.chunk_samples,
            "seed": self.seed,
            "eps": None if self.eps is None else list(self.eps),
            "robust": None if self.robust is None else self.robust.to_dict(),
            "missed_k": self.missed_k,
            "checkpoints": self.checkpoints,
            "simulate": self.simulate,
            "gripper": self.gripper,
            "gripper_hash": self.gripper_hash,
        }
        if d["version"] == EVAL_SPEC_VERSION:
            d["omega"] = self.omega
        if self.eps_source is not None:
            d["eps_source"] = self.eps_source
        if self.param_labels:
            d["param_labels"] = dict(self.param_labels)
        return d

    @classmethod
    def from_request(cls, request: Mapping) -> EvaluationSpec:
        """The spec of an evaluation as a request names it (REST body, CLI flags, a benchmark): one mapping of
        :class:`EvaluationSpec` fields, omitted or None ones at their defaults (``eps``, ``robust`` and
        ``simulate`` keep None: derived from the reference). SpecError naming an unknown field or a bad value."""
        if not isinstance(request, Mapping):
            raise SpecError(f"an evaluation request is an object of fields, got {type(request).__name__}")
        known = {f.name for f in fields(cls)} - {"gripper_hash", *DISPLAY_FIELDS}
        unknown = sorted(set(request) - known)
        if unknown:
            raise SpecError(f"unknown evaluation fields: {unknown}")
        keep_none = {"eps", "robust", "simulate"}
        return cls(**{k: v for k, v in request.items() if v is not None or k in keep_none})

    @classmethod
    def from_dict(cls, d: Mapping) -> EvaluationSpec:
        if not isinstance(d, Mapping):
            raise SpecError(f"evaluation spec must be an object of fields, got {type(d).__name__}")
        d = dict(d)
        version = d.pop("version", EVAL_SPEC_VERSION)
        if isinstance(version, bool) or version not in (1, EVAL_SPEC_VERSION):
            raise SpecError(f"evaluation spec version {version!r} is not 1 or {EVAL_SPEC_VERSION}")
        if version == 1:
            if "omega" in d:
                raise SpecError("a version-1 evaluation spec has no field omega (its omega is graspgrid-v1)")
            d["omega"] = OMEGA_GRASPGRID_V1
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise SpecError(f"unknown evaluation spec fields: {unknown}")
        missing = sorted(k for k in ("sampler", "n") if k not in d)
        if missing:
            raise SpecError(f"evaluation spec lacks {missing}")
        return cls(**d)  # a stored gripper_hash is checked against the gripper named, as SimulationSpec does

    def content_hash(self) -> str:
        """Stable 16-hex-digit hash of every field but the display ones (and the gripper's geometry)."""
        return _hash(_identity(self.to_dict()))


@dataclass(frozen=True)
class EvaluationJobSpec:
    """An evaluation bound to its reference: the job spec the ledger stores for an evaluation job.

    evaluation : what to compute; ``simulate`` resolved to True or False.
    object_id : the object of the reference job.
    reference_job_id : the succeeded grid job whose successful grasps are the reference R.
    grid : the reference's grid spec.
    simulation : the reference's simulation spec, which labels the samples (None: not simulated).
    """

    evaluation: EvaluationSpec
    object_id: str
    reference_job_id: str
    grid: GridSpec
    simulation: SimulationSpec | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.evaluation, EvaluationSpec):
            raise SpecError(f"evaluation must be an EvaluationSpec, got {type(self.evaluation).__name__}")
        if not isinstance(self.grid, GridSpec):
            raise SpecError(f"grid must be a GridSpec, got {type(self.grid).__name__}")
        for name in ("object_id", "reference_job_id"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise SpecError(f"{name} must be a non-empty string, got {getattr(self, name)!r}")
        if self.evaluation.simulate is None:
            raise SpecError("evaluation.simulate must be true or false in a job (resolved against the reference)")
        if self.evaluation.eps is None:
            raise SpecError("evaluation.eps must be explicit in a job (resolved against the reference)")
        if self.evaluation.simulate and self.simulation is None:
            raise SpecError(
                f"simulate: reference job {self.reference_job_id} was not simulated, so there is no "
                "simulation spec to label the samples with; submit with simulate=false "
                "(coverage of the feasible set)"
            )
        if not self.evaluation.simulate and self.simulation is not None:
            raise SpecError("simulation: an evaluation that does not simulate carries no simulation spec")
        if self.evaluation.gripper != self.grid.gripper:
            raise SpecError(
                f"gripper: the evaluation names {self.evaluation.gripper!r}, but reference job "
                f"{self.reference_job_id} was computed with {self.grid.gripper!r}"
            )

    @property
    def num_sample_chunks(self) -> int:
        return self.evaluation.num_sample_chunks

    def to_dict(self) -> dict:
        return {
            "kind": "evaluation",
            "version": EVAL_JOB_VERSION,
            "object_id": self.object_id,
            "reference_job_id": self.reference_job_id,
            "grid": self.grid.to_dict(),
            "simulation": None if self.simulation is None else self.simulation.to_dict(),
            "evaluation": self.evaluation.to_dict(),
        }

    @classmethod
    def from_dict(cls, d) -> EvaluationJobSpec:
        """A stored evaluation job spec (this version, or the flat version 1) -> EvaluationJobSpec."""
        if isinstance(d, EvaluationJobSpec):
            return d
        if not isinstance(d, Mapping) or d.get("kind") != "evaluation":
            raise SpecError("not an evaluation job spec (kind != 'evaluation')")
        version = d.get("version", 1)
        try:
            grid = GridSpec.from_dict(d["grid"])
            simulation = build_sim_spec(d.get("simulation"))
            if version == EVAL_JOB_VERSION:
                evaluation = EvaluationSpec.from_dict(d["evaluation"])
            elif version == 1:
                evaluation = EvaluationSpec(
                    sampler=d["sampler"],
                    params=d["params"],
                    n=d["n"],
                    chunk_samples=d["chunk_samples"],
                    seed=d["seed"],
                    eps=d["eps"],
                    robust=d.get("robust"),
                    missed_k=d["missed_k"],
                    checkpoints=d.get("checkpoints", 12),
                    simulate=simulation is not None,
                    gripper=grid.gripper,
                    omega=OMEGA_GRASPGRID_V1,
                )
            else:
                raise SpecError(f"evaluation job spec version {version!r} is not one of (1, {EVAL_JOB_VERSION})")
            return cls(
                evaluation=evaluation, object_id=d["object_id"], reference_job_id=d["reference_job_id"], grid=grid, simulation=simulation
            )
        except KeyError as e:
            raise SpecError(f"evaluation job spec (version {version}) lacks field {e.args[0]!r}") from None

    def content_hash(self) -> str:
        d = self.to_dict()
        return _hash({**d, "evaluation": _identity(d["evaluation"])})


def _hash(d: dict) -> str:
    blob = json.dumps(d, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


DISPLAY_FIELDS = ("eps_source", "param_labels")  # stored, not part of the content hash


def _identity(d: dict) -> dict:
    """A stored spec dict without its display fields: what the content hash covers."""
    return {k: v for k, v in d.items() if k not in DISPLAY_FIELDS}


def _param_labels(sampler: str, given: Mapping, raw: Mapping, parsed: Mapping) -> dict[str, str]:
    """Text labels of the parameters: those given as text now, plus earlier ones whose value still parses the same."""
    from graspgrid.samplers import sampler_params

    if not isinstance(given, Mapping):
        raise SpecError(f"param_labels must be an object of texts, got {given!r}")
    labels = {}
    for k, text in given.items():
        if not isinstance(text, str):
            raise SpecError(f"param_labels.{k} must be text, got {text!r}")
        if k in parsed and sampler_params(sampler, {k: text}).get(k) == parsed[k]:  # stale labels are dropped
            labels[k] = text
    labels.update({k: v.strip() for k, v in raw.items() if isinstance(v, str) and parsed.get(k) != v})
    return labels


def _radii(eps) -> tuple[float, ...]:
    """cov1 radii: a number or a sequence (list, tuple, 1-D array) of 1 to MAX_EPS numbers -> floats."""
    if isinstance(eps, numbers.Real) and not isinstance(eps, bool):
        eps = [eps]
    if hasattr(eps, "tolist"):  # numpy arrays
        eps = eps.tolist()
    if isinstance(eps, (str, bytes, Mapping)) or not isinstance(eps, Sequence):
        raise SpecError(f"eps must be a list of radii [rad], got {eps!r}")
    if not 1 <= len(eps) <= MAX_EPS:
        raise SpecError(f"eps needs 1 to {MAX_EPS} radii in [0, {MAX_RADIUS:g}) rad, got {len(eps)}")
    return tuple(validate.number("eps", e, 0.0, MAX_RADIUS, hi_open=True) for e in eps)
