"""Linearization validity on real flights: the band exit on a real run table, and the amplitude
sweep.

The sweep is the one the session's shared short night flies after its scenarios (tests/conftest.py,
``short_night``: ``nightly --sweep clean_a``, three 6 s flights on two workers through
:func:`cosim.runs.sweep.run_sweep`), read back from the night's summary and its sweep folder.
Budget: reading files, beside the shared night.
"""

import json

import numpy as np
import pandas as pd
import pytest
from test_nightly_helpers import SWEEP_AMPLITUDES_DEG as AMPLITUDES_DEG
from test_nightly_helpers import summary

from cosim.analysis.validity import DEFAULT_BOUND_DEG, departure
from cosim.infra.units import DEG_PER_RAD

# Not in `make test-fast` (issue 22): the real short night's validity sweep.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sweep(short_night):
    """The sweep's result as run_sweep wrote it (sweep.json, NaN kept), and the night's summary."""
    path = short_night["out"] / "validity_sweep" / "sweep.json"
    assert path.exists(), short_night["proc"].stderr
    return json.loads(path.read_text()), summary(short_night["out"])[0]


def test_sweep_flies_every_amplitude_and_writes_its_summary(sweep):
    result, night = sweep
    assert result["key"] == "reference.fpa[0].fpa_deg"
    assert [p["amplitude"] for p in result["points"]] == list(AMPLITUDES_DEG)
    assert all(p["status"] in ("ok", "diverged") for p in result["points"]), result["points"]
    recorded = night["validity_sweep"]  # what the night shows in its index
    assert recorded["envelope"] == result["envelope"] and result["bound_deg"] == DEFAULT_BOUND_DEG
    assert recorded["bound_deg"] == DEFAULT_BOUND_DEG


def test_prediction_error_grows_with_amplitude(sweep):
    result, _ = sweep
    errors = [p["max_error_deg"] for p in result["points"]]
    # the linear model is exact in the small-signal limit; a 12 times larger step must show a larger
    # gap
    assert errors[-1] > errors[0]


def test_envelope_brackets_the_bound(sweep):
    result, _ = sweep
    env = result["envelope"]
    errors = {p["amplitude"]: p["max_error_deg"] for p in result["points"]}
    if env["kind"] == "crossed":
        lo, hi = env["between"]
        assert errors[lo] <= result["bound_deg"] < errors[hi] or not np.isfinite(errors[hi])
        assert lo <= env["envelope"] <= hi
    elif env["kind"] == "above_range":
        assert all(e <= result["bound_deg"] for e in errors.values())
    else:
        assert errors[min(errors)] > result["bound_deg"]


def test_first_exit_on_a_real_table_is_the_first_sample_outside_the_band(sweep):
    result, _ = sweep
    largest = result["points"][-1]
    table = pd.read_parquet(f"{largest['run_dir']}/timeseries.parquet")
    res = departure(table)
    fpa = res["signals"]["fpa"]
    err_deg = np.abs(table["plant.fpa_rad"] - table["linear.fpa_rad"]).to_numpy() * DEG_PER_RAD
    if fpa["first_exit_time_s"] is None:
        assert np.all(err_deg <= fpa["band"])
    else:
        i = int(np.flatnonzero(table["time_s"].to_numpy() == fpa["first_exit_time_s"])[0])
        assert np.all(err_deg[:i] <= fpa["band"]) and err_deg[i] > fpa["band"]
        assert (
            res["condition"]["time_s"] <= fpa["first_exit_time_s"]
            or res["first"]["signal"] != "fpa"
        )
        assert abs(fpa["error_at_exit"]) == pytest.approx(
            err_deg[i], rel=1e-12
        )  # same numbers, two routes
