"""Designs cached on disk by their design hash (cosim/design/cache.py, issue 22)."""

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from cosim import PROJECT_ROOT
from cosim.design import cache, pipeline
from cosim.design.model import DEFAULT_MODEL_PATH
from cosim.infra.provenance import hash_file


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    folder = tmp_path / "designs"
    monkeypatch.setenv("COSIM_CACHE_DIR", str(folder))
    monkeypatch.setattr(pipeline, "_CACHE", {})  # nothing from this process's earlier designs
    monkeypatch.setattr(pipeline, "_FAILED", {})
    return folder


def _same(a, b):
    assert a.to_dict() == b.to_dict()
    for key, value in a.data.items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, b.data[key]), key


def test_a_design_is_written_once_and_read_back_exactly(cache_dir):
    built = pipeline.build_design("paper")
    entries = list(cache_dir.glob("*.json"))
    assert len(entries) == 1
    digest = cache.design_hash("paper", hash_file(DEFAULT_MODEL_PATH), None, None)
    assert entries[0].name == f"{digest}.json"
    pipeline._CACHE.clear()
    read = cache.load(digest)
    assert read is not None
    _same(read, built)
    _same(pipeline.build_design("paper"), built)  # from the disk, the same artifact
    assert len(list(cache_dir.glob("*.json"))) == 1


def test_a_design_without_solution_is_recorded_and_refused_again_without_solving(
    cache_dir, monkeypatch
):
    # The solver's failure is replaced by one that counts its calls: what is checked is that the
    # cache keeps the reason and replays it (the real failure: tests/test_bad_files_one_line.py).
    calls = []

    def no_solution(*args):
        calls.append(args)
        raise pipeline.lmi_mod.SynthesisError(
            "min trace(Z) at gamma_2 = 63.15: status solver_error"
        )

    monkeypatch.setattr(pipeline, "_build", no_solution)
    for _ in range(2):
        with pytest.raises(pipeline.lmi_mod.SynthesisError, match="63.15: status solver_error"):
            pipeline.build_design("synthesized", allocation_weights=[0.001, 0.001])
    assert len(calls) == 1  # the second came from this process's record
    (entry,) = cache_dir.glob("*.json")
    assert json.loads(entry.read_text(encoding="utf-8"))["failure"].endswith("solver_error")
    assert cache.load(entry.stem) is None  # a failure is no design
    pipeline._FAILED.clear()
    with pytest.raises(pipeline.lmi_mod.SynthesisError, match="solver_error"):
        pipeline.build_design("synthesized", allocation_weights=[0.001, 0.001])
    assert len(calls) == 1  # ... and the third from the disk
    with pytest.raises(pipeline.lmi_mod.SynthesisError):  # without the cache it is solved again
        pipeline.build_design("synthesized", allocation_weights=[0.001, 0.001], use_cache=False)
    assert len(calls) == 2


def test_each_input_is_its_own_hash():
    model = hash_file(DEFAULT_MODEL_PATH)
    hashes = {
        cache.design_hash("paper", model, None, None),
        cache.design_hash("synthesized", model, None, None),
        cache.design_hash("synthesized", "0" * 64, None, None),
        cache.design_hash("synthesized", model, (1.0, 2.0), None),
        cache.design_hash("synthesized", model, None, 20.0),
        cache.design_hash("synthesized", model, None, None, {"gamma_slack": 2.0}),
        cache.design_hash(
            "lqr", model, None, None, {"autothrottle": "matched", "engine_lag_s": 1.67}
        ),
    }
    assert len(hashes) == 7
    # no design options: the hash the paper's choices had before the options existed
    plain = cache.design_hash("synthesized", model, None, None)
    assert cache.design_hash("synthesized", model, None, None, {}) == plain


def test_a_changed_model_file_builds_a_new_design(cache_dir, tmp_path):
    model = tmp_path / "design_model.toml"
    model.write_text(DEFAULT_MODEL_PATH.read_text(encoding="utf-8"), encoding="utf-8")
    pipeline.build_design("paper", model_path=model)
    model.write_text(model.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    pipeline.build_design("paper", model_path=model)
    assert len(list(cache_dir.glob("*.json"))) == 2


def test_a_damaged_entry_is_rebuilt(cache_dir):
    built = pipeline.build_design("paper")
    (entry,) = cache_dir.glob("*.json")
    entry.write_text('{"design_hash": "trunc', encoding="utf-8")
    pipeline._CACHE.clear()
    _same(pipeline.build_design("paper"), built)
    assert json.loads(entry.read_text(encoding="utf-8"))["design_hash"] == entry.stem


def test_an_entry_of_another_hash_is_not_read(cache_dir):
    pipeline.build_design("paper")
    (entry,) = cache_dir.glob("*.json")
    other = cache_dir / ("f" * 64 + ".json")
    other.write_text(entry.read_text(encoding="utf-8"), encoding="utf-8")
    assert cache.load("f" * 64) is None


def test_the_cache_can_be_turned_off(cache_dir, monkeypatch):
    monkeypatch.setenv("COSIM_DESIGN_CACHE", "off")
    pipeline.build_design("paper")
    assert not cache_dir.exists()


def test_without_the_cache_nothing_is_read_or_written(cache_dir):
    pipeline.build_design("paper", use_cache=False)
    assert not cache_dir.exists()


def test_racing_writers_leave_a_whole_entry(cache_dir):
    design = pipeline.build_design("paper", use_cache=False)
    digest = "a" * 64
    seen = []

    def write():
        for _ in range(5):
            assert cache.store(digest, design)

    def read():
        for _ in range(20):
            found = cache.load(digest)
            seen.append(found is None or found.to_dict() == design.to_dict())

    threads = [threading.Thread(target=write) for _ in range(3)] + [threading.Thread(target=read)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(seen)
    assert [p.name for p in cache_dir.iterdir()] == [f"{digest}.json"]  # no temporary left


@pytest.mark.slow  # issue 22: not in make test-fast
def test_a_run_with_a_cached_design_imports_no_design_solver_nor_plotting(tmp_path):
    """What a run of the paper's gains imports once its design is cached: neither cvxpy nor
    python-control (which imports matplotlib.pyplot), nor scipy.signal."""
    code = (
        "import sys\n"
        "from cosim.config.scenario import load_scenario\n"
        "from cosim.runs.runner import run_scenario\n"
        "sc = load_scenario(sys.argv[1], overrides={'scenario.duration_s': 51.0})\n"
        "run_scenario(sc, sys.argv[2], progress=False, write_report=False)\n"
        "print(sorted(m for m in ('cvxpy', 'control', 'scipy.signal', 'matplotlib') "
        "if m in sys.modules))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(PROJECT_ROOT), COSIM_CACHE_DIR=str(tmp_path / "c"))
    scenario = str(PROJECT_ROOT / "scenarios" / "stab_runaway.toml")
    printed = []
    for i in range(2):  # the first builds the design (and may import anything), the second reads
        proc = subprocess.run(
            [sys.executable, "-c", code, scenario, str(tmp_path / f"run{i}")],
            cwd=PROJECT_ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        printed.append(proc.stdout.strip().splitlines()[-1])
    assert printed[1] == "[]", printed
    assert len(list((tmp_path / "c").glob("*.json"))) == 1
