"""One dialect across the CLI: ``--job ID``, ``--store DIR``, ``--ledger PATH`` (one default, ``<store>/ledger.sqlite``,
for run, evaluate and serve), ``-q/--quiet`` everywhere; the old spellings still work for a release and warn once;
``coverage`` reads what ``export`` writes and takes its default ε from the reference as ``evaluate`` does.

The jobs are real (chunks run by the worker's own ``run_chunk`` in this process, no Ray); the evaluate calls stop
before Ray (a reference still queued, a gripper mismatch), so nothing here starts a cluster.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from cli.cmd_serve import settings_from_args
from cli.common import LEDGER_NAME, ledger_path
from cli.main import build_parser, main
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.evaluation import default_eps
from graspgrid.scoring.metrics import omega_value
from graspgrid.simulation.spec import SimulationSpec
from scheduler.dispatch import write_manifest
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger

GRID = GridSpec(step=0.03, so3_level=0, chunk_size=1024)  # builtin box: a few hundred feasible poses in 5 chunks


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """A results store with its ledger at <store>/ledger.sqlite: one simulated job, finished; one still queued."""
    from workers.chunk_task import run_chunk

    root = tmp_path_factory.mktemp("store")
    store, ledger = ResultsStore(root), Ledger(str(root / LEDGER_NAME))
    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    job, _ = submit_job(ledger, GridJobSpec(box.object_id, GRID, SimulationSpec()))
    while claimed := ledger.claim(16):
        for job_id, k, spec in claimed:
            m = run_chunk(store.uri, job_id, spec, k)
            ledger.commit_chunk(job_id, k, m)
    assert ledger.get_job(job.job_id).state == "succeeded"
    write_manifest(ledger, store, job.job_id)
    ledger.mark_published(job.job_id)  # what the dispatcher does once the manifest is out
    queued = submit_job(ledger, GridJobSpec(box.object_id, GridSpec(step=0.05, so3_level=0)))[0].job_id
    ledger.close()
    return {"root": root, "simulated": job.job_id, "queued": queued}


def _cli(capsys, *args):
    """(exit code, stdout, stderr) of the CLI run in this process."""
    capsys.readouterr()
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _summary(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


def _leaves(parser: argparse.ArgumentParser, prefix=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield " ".join(prefix), parser
        return
    for name, p in subs[0].choices.items():
        yield from _leaves(p, (*prefix, name))


def _options(p: argparse.ArgumentParser) -> set[str]:
    return {s for a in p._actions if a.help != argparse.SUPPRESS for s in a.option_strings}


# ------------------------------------------------------------------ spellings and help


def test_every_subcommand_takes_quiet_and_the_shared_spellings():
    leaves = dict(_leaves(build_parser()))
    assert {"so3", "grid-size", "run", "fetch-ycb", "serve", "export", "gripper list", "gripper check"} <= set(leaves)
    for name, p in leaves.items():
        assert {"-q", "--quiet"} <= _options(p), name
    for name in ("export", "evaluate", "select", "view", "coverage"):
        assert "--job" in _options(leaves[name]), name
    for name in ("run", "evaluate", "serve", "export", "select", "view", "coverage"):
        assert "--store" in _options(leaves[name]), name
    for name in ("run", "evaluate", "serve", "export", "select", "coverage"):
        assert "--ledger" in _options(leaves[name]), name
    for name in ("evaluate", "run"):  # the old spellings are accepted but not advertised
        assert not {"--reference-job", "--out"} & _options(leaves[name]), name
        assert "--reference-job" not in leaves[name].format_help() and "--out" not in leaves[name].format_help()
    for name in ("view", "grid-size"):  # the object's density changes neither the grid nor the drawing
        assert "--density" not in leaves[name].format_help(), name


def test_help_names_any_gripper_not_only_the_panda():
    text = build_parser().format_help()
    assert "Franka Panda hand" not in text and "franka_panda" in text and "--gripper" in text
    from graspgrid.grippers import builtin_names

    help_run = dict(_leaves(build_parser()))["run"].format_help()
    assert all(name in help_run for name in builtin_names())


@pytest.mark.parametrize(
    "argv, dest, value, warning",
    [
        (["evaluate", "--reference-job", "J", "--sampler", "uniform", "--n", "1"], "job", "J", "--reference-job is deprecated, use --job"),
        (["evaluate", "--job", "J", "--out", "D", "--sampler", "uniform", "--n", "1"], "store", "D", "--out is deprecated, use --store"),
        (["run", "--out", "D"], "store", "D", "--out is deprecated, use --store"),
        (["export", "J", "--format", "npz", "--out", "x.npz"], "job", "J", "export JOB is deprecated, use --job JOB"),
        (["export", "--format", "npz", "--out", "x.npz", "J"], "job", "J", "export JOB is deprecated, use --job JOB"),
        (["grid-size", "--object", "builtin:box", "--density", "300"], "object", "builtin:box", "--density is deprecated"),
        (["view", "--job", "J", "--density", "300"], "job", "J", "--density is deprecated"),
    ],
)
def test_old_spellings_parse_and_warn_once(capsys, argv, dest, value, warning):
    args = build_parser().parse_args(argv)
    assert getattr(args, dest) == value
    err = capsys.readouterr().err
    assert err.count(f"graspgrid: {warning}") == 1, err


def test_new_spellings_do_not_warn_and_an_old_one_twice_warns_once(capsys):
    args = build_parser().parse_args(["evaluate", "--job", "J", "--store", "D", "--ledger", "L", "--sampler", "uniform", "--n", "1", "-q"])
    assert (args.job, args.store, args.ledger, args.quiet) == ("J", "D", "L", True)
    assert capsys.readouterr().err == ""
    args = build_parser().parse_args(["evaluate", "--reference-job", "J", "--reference-job", "J", "--sampler", "uniform", "--n", "1"])
    assert args.job == "J" and capsys.readouterr().err.count("deprecated") == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--job", "J", "--reference-job", "K", "--sampler", "uniform", "--n", "1"],
        ["evaluate", "--reference-job", "K", "--job", "J", "--sampler", "uniform", "--n", "1"],
        ["run", "--store", "A", "--out", "B"],
        ["export", "K", "--job", "J", "--format", "npz", "--out", "x.npz"],
        ["export", "--format", "npz", "--out", "x.npz"],  # no job under either spelling
        ["evaluate", "--sampler", "uniform", "--n", "1"],
    ],
)
def test_conflicting_or_missing_spellings_are_usage_errors(capsys, argv):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "give different values" in err or "required: --job" in err, err


# ------------------------------------------------------------------ one default ledger


def test_one_default_ledger_for_run_evaluate_and_serve(tmp_path, monkeypatch):
    store = tmp_path / "store"
    want = store / LEDGER_NAME
    parse = build_parser().parse_args
    assert ledger_path(parse(["run", "--store", str(store)])) == want
    assert ledger_path(parse(["evaluate", "--job", "J", "--store", str(store), "--sampler", "uniform", "--n", "1"])) == want
    assert ledger_path(parse(["run", "--out", str(store)])) == want  # the deprecated spelling: the same store, the same ledger
    assert ledger_path(parse(["run", "--store", str(store), "--ledger", str(tmp_path / "l.sqlite")])) == tmp_path / "l.sqlite"

    for k in ("GRASPGRID_LEDGER", "GRASPGRID_STORE", "GRASPGRID_TOKEN"):
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("GRASPGRID_DEV_MODE", "1")
    assert settings_from_args(parse(["serve", "--store", str(store)])).ledger == str(want)
    assert settings_from_args(parse(["serve", "--store", f"file://{store}"])).ledger == str(want)
    assert settings_from_args(parse(["serve"])).ledger == str(Path("results") / LEDGER_NAME)  # the default store's
    assert settings_from_args(parse(["serve", "--ledger", str(tmp_path / "x.sqlite")])).ledger == str(tmp_path / "x.sqlite")
    from service.settings import Settings

    remote = settings_from_args(parse(["serve", "--store", "s3://bucket/prefix"]))
    assert remote.ledger == Settings.model_fields["ledger"].default  # no local directory: the settings' own default
    monkeypatch.setenv("GRASPGRID_LEDGER", str(tmp_path / "env.sqlite"))
    assert settings_from_args(parse(["serve", "--store", str(store)])).ledger == str(tmp_path / "env.sqlite")
    with pytest.raises(Exception, match="--ledger"):
        ledger_path(parse(["run", "--store", "s3://bucket/prefix"]))


def test_run_new_and_old_store_spelling(tmp_path, capsys):
    base = ["run", "--in-process", "--no-simulate", "--step", "0.04", "--level", "0"]
    code, out, err = _cli(capsys, *base, "--store", tmp_path / "new", "-q")
    assert code == 0 and err == "", err
    assert _summary(out)["results"].startswith(str((tmp_path / "new").resolve()))
    code, out, err = _cli(capsys, *base, "--out", tmp_path / "old", "-q")  # -q: no messages, but the deprecation still shows
    assert code == 0 and err.count("graspgrid: --out is deprecated, use --store") == 1, err
    assert _summary(out)["results"].startswith(str((tmp_path / "old").resolve()))


# ------------------------------------------------------------------ export


def test_export_job_option_quiet_and_the_old_positional(jobs, tmp_path, capsys):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    code, out, err = _cli(capsys, "export", "--job", jobs["simulated"], "--store", jobs["root"], "--format", "npz", "--out", a, "-q")
    assert code == 0 and err == "", err  # -q: no progress lines
    assert _summary(out)["job_id"] == jobs["simulated"]
    code, out, err = _cli(capsys, "export", jobs["simulated"], "--store", jobs["root"], "--format", "npz", "--out", b)
    assert code == 0 and err.count("graspgrid: export JOB is deprecated, use --job JOB") == 1
    assert "export: " in err  # progress, without -q
    assert a.read_bytes() == b.read_bytes()


def test_export_asks_the_named_ledger(jobs, tmp_path, capsys):
    args = ["export", "--job", jobs["queued"], "--store", jobs["root"], "--format", "npz", "--out", tmp_path / "q.npz", "-q"]
    code, _, err = _cli(capsys, *args)
    assert code == 2 and "has not finished (queued)" in err  # the store's ledger, by default
    code, _, err = _cli(capsys, *args, "--ledger", jobs["root"] / LEDGER_NAME)
    assert code == 2 and "has not finished (queued)" in err
    code, _, err = _cli(capsys, *args, "--ledger", tmp_path / "elsewhere.sqlite")
    assert code == 2 and "unknown job" in err


# ------------------------------------------------------------------ evaluate (stops before Ray)


def test_evaluate_new_and_old_spellings_reach_the_reference(jobs, tmp_path, capsys):
    common = ["--sampler", "uniform", "--n", "10", "-q"]
    code, _, err = _cli(capsys, "evaluate", "--job", jobs["queued"], "--store", jobs["root"], *common)
    assert code == 3 and f"reference job {jobs['queued']} is still queued" in err and "deprecated" not in err, err
    code, _, err = _cli(capsys, "evaluate", "--reference-job", jobs["queued"], "--out", jobs["root"], *common)
    assert code == 3 and "is still queued" in err, err
    assert err.count("--reference-job is deprecated, use --job") == 1 and err.count("--out is deprecated, use --store") == 1
    # a succeeded reference through --ledger: refused only for naming another gripper than the reference's
    code, _, err = _cli(
        capsys, "evaluate", "--job", jobs["simulated"], "--store", jobs["root"], "--ledger", jobs["root"] / LEDGER_NAME,
        "--gripper", "robotiq_2f85", *common,
    )  # fmt: skip
    assert code == 2 and "gripper" in err and jobs["simulated"] in err, err
    code, _, err = _cli(capsys, "evaluate", "--job", jobs["simulated"], "--store", tmp_path / "nowhere", *common)
    assert code == 2 and "no ledger.sqlite" in err
    code, _, err = _cli(
        capsys, "evaluate", "--job", jobs["simulated"], "--store", jobs["root"], "--ledger", tmp_path / "no.sqlite", *common
    )
    assert code == 2 and "no ledger at" in err


# ------------------------------------------------------------------ coverage reads export's formats


@pytest.fixture(scope="module")
def exports(jobs, tmp_path_factory):
    out = tmp_path_factory.mktemp("exports")
    files = {}
    for fmt, suffix, extra in (("acronym", "h5", []), ("npz", "npz", []), ("graspgen", "json", ["--successes-only"])):
        files[fmt] = out / f"box.{suffix}"
        args = ["export", "--job", jobs["simulated"], "--store", str(jobs["root"]), "--format", fmt, "--out", str(files[fmt]), "-q"]
        assert main([*args, *extra]) == 0
    return files


def test_coverage_reads_the_acronym_export_with_eps_from_the_reference(jobs, exports, capsys):
    code, out, err = _cli(capsys, "coverage", "--reference", exports["acronym"], "--samples", exports["acronym"], "-q")
    assert code == 0, err
    cov = _summary(out)
    want_eps, want_source = default_eps(GRID.step, GRID.so3_level, omega_value("paper"))
    assert cov["eps"] == list(want_eps) and cov["eps_source"] == want_source  # as evaluate derives it
    assert set(cov["cov1"]) == {f"{e:.6g}" for e in want_eps} and set(cov["cov1"].values()) == {1.0}
    manifest = ResultsStore(jobs["root"]).read_manifest(jobs["simulated"])
    assert cov["reference_labels"] == "simulated" and 0 < cov["references"] < manifest["rows"]
    assert cov["samples"] == manifest["rows"]  # every exported grasp, held or dropped
    assert cov["precision"] == pytest.approx(cov["references"] / cov["samples"])  # the export's labels were read
    # the same reference read from the store by --job: the same set, the same radii
    code, out, err = _cli(capsys, "coverage", "--job", jobs["simulated"], "--store", jobs["root"], "--samples", exports["acronym"])
    assert code == 0, err
    by_job = _summary(out)
    assert by_job["eps"] == cov["eps"] and by_job["references"] == cov["references"] and by_job["cov1"] == cov["cov1"]


def test_coverage_reads_every_export_format(jobs, exports, capsys):
    robust = ["--robust-eps", "40mm", "--gamma", "0.05"]
    results = {}
    for fmt in ("acronym", "npz", "graspgen"):
        code, out, err = _cli(capsys, "coverage", "--reference", exports[fmt], "--samples", exports[fmt], *robust)
        assert code == 0, (fmt, err)
        results[fmt] = _summary(out)
    code, out, err = _cli(capsys, "coverage", "--job", jobs["simulated"], "--store", jobs["root"], "--samples", exports["npz"], *robust)
    assert code == 0, err
    results["job"] = _summary(out)
    refs = {k: (r["references"], r["robust"]["size"], r["eps"]) for k, r in results.items()}
    assert len(set(map(str, refs.values()))) == 1, refs  # the same successful grasps and robust set from each
    assert results["job"]["references"] > 0 and results["job"]["robust"]["size"] > 0
    assert results["graspgen"]["samples"] == results["graspgen"]["references"]  # --successes-only
    assert results["npz"]["precision"] == pytest.approx(results["acronym"]["precision"])
    # given radii still win
    code, out, _ = _cli(capsys, "coverage", "--reference", exports["npz"], "--samples", exports["npz"], "--eps", "0", "10mm")
    assert code == 0 and _summary(out)["eps_source"] == "given" and _summary(out)["eps"] == pytest.approx([0.0, np.pi / 36])


def test_coverage_refuses_a_foreign_file_as_reference(tmp_path, exports, capsys):
    import h5py

    foreign = tmp_path / "foreign.h5"  # an ACRONYM data-set file: grasps, no graspgrid grid record
    with h5py.File(exports["acronym"], "r") as f:
        T = f["grasps/transforms"][()]
    with h5py.File(foreign, "w") as f:
        f["grasps/transforms"] = T
        f["grasps/qualities/flex/object_in_gripper"] = np.ones(len(T), np.int64)
    code, _, err = _cli(capsys, "coverage", "--reference", foreign, "--samples", exports["npz"])
    assert code == 2 and "no grid_spec" in err
    code, out, err = _cli(capsys, "coverage", "--reference", exports["npz"], "--samples", foreign)  # fine as samples
    assert code == 0 and _summary(out)["precision"] == 1.0, err
