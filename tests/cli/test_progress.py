"""Progress of the long commands: plain lines on a non-terminal stderr, nothing under --quiet."""

from __future__ import annotations

import io
import json
import re
import subprocess
import sys

from cli.main import main
from cli.progress import CommandProgress

GRASPGRID = [sys.executable, "-m", "cli.main"]
FILTER = ["filter", "--object", "builtin:box", "--step", "0.02", "--level", "0", "--chunk-size", "1000", "--all"]


def _run(*args):
    return subprocess.run([*GRASPGRID, *args], capture_output=True, text=True)


def test_filter_all_prints_plain_progress_lines_to_stderr(tmp_path):
    r = _run(*FILTER, "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)  # stdout is the JSON summary only
    chunks = summary["chunks"]
    assert chunks >= 10
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("filter: ")]
    assert lines, r.stderr
    assert re.match(rf"filter: 1/{chunks} chunks \(\d+ %\)", lines[0])
    assert lines[-1].startswith(f"filter: {chunks}/{chunks} chunks (100 %), ") and " chunks/s" in lines[-1]
    assert any("ETA " in ln for ln in lines[:-1])
    assert len(lines) <= 21  # about one line per 5 %, not one per update


def test_quiet_leaves_only_the_json_summary(tmp_path):
    r = _run(*FILTER, "--out", str(tmp_path), "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    assert json.loads(r.stdout)["chunks"] >= 10


def test_sample_progress_and_quiet(tmp_path, capsys):
    args = ["sample", "--object", "builtin:box", "--sampler", "uniform", "--n", "50", "--out", str(tmp_path / "s.npy")]
    assert main(args) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["n"] == 50
    assert re.search(r"^sample: 50/50 samples \(100 %\)", out.err, re.M), out.err
    assert main([*args, "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.err == "" and json.loads(out.out)["n"] == 50


def test_plain_lines_every_five_percent_and_once_at_the_end():
    stream = io.StringIO()
    with CommandProgress("x", 200, unit="items", stream=stream) as p:
        for _ in range(200):
            p.advance()
        p.update(200)  # a repeated final update writes no second last line
    lines = stream.getvalue().splitlines()
    assert len(lines) == 21 and lines[-1].startswith("x: 200/200 items (100 %)")
    assert [int(re.match(r"x: (\d+)/", ln).group(1)) for ln in lines[:3]] == [1, 10, 20]


def test_a_terminal_gets_a_rich_bar_and_quiet_gets_nothing():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Tty()
    with CommandProgress("run", 4, stream=tty) as p:
        assert p.tty and p._bar is not None
        p.update(4)
    quiet = io.StringIO()
    with CommandProgress("run", 4, stream=quiet, quiet=True) as p:
        p.update(2)
        p.update(4)
    assert quiet.getvalue() == ""
