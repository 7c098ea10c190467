"""A continuous NonlinearIOSystem controller costs a bounded integration per controller period
(issue 24, class 7): a stiff one (x' = -1e9 x) is a failed run with its reason and data kept, not a
flight that never ends; what the user's system raises is a failed run too. Through the real CLI.
The bounded integration takes the steps ``solve_ivp`` takes, bit for bit."""

import json

import control
import numpy as np
import pandas as pd
import pytest
from reliability_helpers import run_cli
from scipy.integrate import solve_ivp

from cosim.controllers.statespace import MAX_RK45_STEPS_PER_TICK, _integrate

SCENARIO = """[scenario]
name = "{name}"
verifies = "a NonlinearIOSystem controller's integration is bounded"
duration_s = 1.0

[controller]
kind = "statespace"
system = "{module}:system"
inputs = ["fpa_error_rad"]
outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]
"""
#: Each system is an ordinary first-order lag until t = 0.5 s, so the run has rows to keep (and
#: nothing at load or at trim could tell): then x' = -1e9 x, which RK45 needs ~2.4e6 steps per
#: 1/120 s for (measured: a 2 s flight not done after 40 s), an update that raises, or one that
#: returns NaN (the integrator fails).
MODULE = """import control
import numpy as np


def update(t, x, u, params):
    if t < 0.5:
        return -np.asarray(x) + u[0]
    if "{name}" == "stiff":
        return -1e9 * np.asarray(x) + u[0]
    if "{name}" == "nan":
        return np.array([np.nan])
    raise ValueError("update failed")


def system():
    return control.NonlinearIOSystem(
        update, lambda t, x, u, p: np.zeros(3), states=1, inputs=1, outputs=3
    )
"""


@pytest.mark.slow  # RK45 to its 1000-step bound, three runs
@pytest.mark.parametrize(
    "name, reason",
    [
        ("stiff", f"RK45 took {MAX_RK45_STEPS_PER_TICK} steps, the limit per controller period"),
        ("raising", "raised ValueError: update failed"),
        ("nan", "RK45 failed at t = 0.5 s"),  # solve_ivp returned its last state, and flew on
    ],
)
def test_a_stiff_or_raising_system_is_a_failed_run_with_its_data(tmp_path, name, reason):
    module = f"sys_{name}"
    (tmp_path / f"{module}.py").write_text(MODULE.format(name=name), encoding="utf-8")
    (tmp_path / "s.toml").write_text(SCENARIO.format(name=name, module=module), encoding="utf-8")
    proc = run_cli("run", "s.toml", "--out", "run", "--no-report", tmpdir=tmp_path / "tmp",
                   cwd=tmp_path, timeout=120)  # fmt: skip
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text(encoding="utf-8"))
    for flight in ("airframe", "nominal", "linear_cl"):
        outcome = manifest["flights"][flight]
        assert outcome["status"] == "failed", (flight, outcome)
        assert f"system {module}:system" in outcome["reason"] and reason in outcome["reason"]
        assert 0.45 < outcome["time_s"] <= 0.5, outcome  # the tick whose period reaches 0.5 s
    # the data kept: the rows up to the failure
    assert len(pd.read_parquet(tmp_path / "run" / "timeseries.parquet")) >= 55
    assert list((tmp_path / "tmp").iterdir()) == []


@pytest.mark.parametrize("rate", [1.0, 1e3, 1e5])
def test_the_bounded_integration_is_solve_ivps_bit_for_bit(rate):
    sys_ = control.NonlinearIOSystem(
        lambda t, x, u, p: -rate * np.asarray(x) + np.sin(t) * u[0],
        lambda t, x, u, p: x,
        states=1,
        inputs=1,
        outputs=1,
    )
    u, x = np.array([0.3]), np.array([0.1])

    def fun(t, xx):
        return sys_.dynamics(t, xx, u)

    for t0 in (0.0, 0.5, 7.25):
        expected = solve_ivp(fun, (t0, t0 + 1 / 120), x, rtol=1e-8, atol=1e-10).y[:, -1]
        np.testing.assert_array_equal(_integrate(fun, t0, 1 / 120, x), expected)
