"""The synthesis without its cross-checks (issue 22): the same gains, the checks said to be
skipped, the caches left alone, and ``cosim design --no-cross-checks`` through the real CLI."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.design import build_design, cache, pipeline

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _synthesis(design):
    return design["solver"]["synthesis"]


@pytest.mark.slow  # two full syntheses
def test_without_cross_checks_the_gains_are_the_same_and_the_record_says_what_was_skipped(
    monkeypatch,
):
    full = build_design("synthesized", use_cache=False)
    writes = []
    monkeypatch.setattr(cache, "store", lambda *a: writes.append(a))
    monkeypatch.setattr(pipeline.disk_cache, "store", lambda *a: writes.append(a))
    before = dict(pipeline._CACHE)
    quick = build_design("synthesized", cross_checks=False)  # use_cache=True: ignored here
    assert writes == [] and pipeline._CACHE == before  # an incomplete design is not cached
    for key in ("F", "E", "L1", "L2"):
        assert np.array_equal(np.asarray(full[key]), np.asarray(quick[key])), key
    assert full["beta"] == quick["beta"]
    s_full, s_quick = _synthesis(full), _synthesis(quick)
    assert "cross_checks" not in s_full  # a complete artifact is what it always was
    assert s_full["F_lqr_lmi"] is not None and s_full["status_at_printed_bound"] is not None
    assert s_quick["cross_checks"] is False
    assert s_quick["F_lqr_lmi"] is None and s_quick["scs_second_opinion"] == {}
    assert s_quick["gamma_2_printed_bound"] is None and s_quick["status_at_printed_bound"] is None
    # what decides F was solved alike
    for key in ("status_at_bound", "smallest_feasible_gamma_2", "solved_at_gamma_2"):
        assert s_full[key] == s_quick[key], key


def _design(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "cosim", "design", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={"PYTHONPATH": str(PROJECT_ROOT), "PATH": "/usr/bin:/bin"},
    )


@pytest.mark.slow  # a synthesis through the CLI
def test_cosim_design_no_cross_checks_writes_the_record_and_lqr_refuses_it(tmp_path):
    out = tmp_path / "quick.json"
    proc = _design("--gains", "synthesized", "--no-cross-checks", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    # one feasibility row (the computed bound; not the paper's printed one) and no SCS opinion
    rows = [r for r in proc.stdout.splitlines() if r.startswith("LMI (37),(41)-(43) feasible at")]
    assert len(rows) == 1, proc.stdout
    assert "SCS" not in proc.stdout
    artifact = json.loads(out.read_text())
    assert artifact["solver"]["synthesis"]["cross_checks"] is False
    refused = _design(
        "--law", "lqr", "--no-cross-checks", "--out", str(tmp_path / "s.toml"), cwd=tmp_path
    )
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1 and "--no-cross-checks" in refused.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["quick.json"]
