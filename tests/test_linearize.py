"""Linearization of the JSBSim airframe at trim against the paper's A_p, B_p (issue 3's
tolerances)."""

import json

import numpy as np
import pytest

from cosim.analysis.linearize import (
    POSITION_NAMES,
    STATE_NAMES,
    compare,
    entry_ok,
    linearize_plant,
    modes,
    paper_model,
)
from cosim.cli import main as cli_main
from cosim.plants.jsbsim_plant import JSBSimPlant

# Not in `make test-fast` (issue 22): trims and linearizations of both airframes.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper():
    return paper_model()


def _linearize(aircraft):
    with JSBSimPlant(aircraft=aircraft) as plant:
        trim = plant.trim()
        return linearize_plant(plant), trim


@pytest.fixture(scope="module")
def calibrated():
    return _linearize("b747_ftc")


def test_every_entry_within_tolerance(calibrated, paper):
    lin, _ = calibrated
    paper_A, paper_B, _ = paper
    for M, P, cols in ((lin.A, paper_A, STATE_NAMES), (lin.B, paper_B, POSITION_NAMES)):
        for i, row in enumerate(STATE_NAMES):
            for j, col in enumerate(cols):
                # issue 3: 10 % of the paper's entry, or 0.02 where it is below 0.2 in magnitude
                assert entry_ok(M[i, j], P[i, j]), (
                    f"d{row}/d{col}: {M[i, j]:.4f} vs paper {P[i, j]:.4f}"
                )


def test_modes_and_thrust_within_tolerance(calibrated, paper):
    lin, trim = calibrated
    paper_A, paper_B, point = paper
    ours, theirs = modes(lin.A), modes(paper_A)
    for mode in ("short_period", "phugoid"):
        # issue 3: natural frequencies within 5 %, damping ratios within 0.03
        assert ours[mode]["wn_rad_s"] == pytest.approx(theirs[mode]["wn_rad_s"], rel=0.05), mode
        assert ours[mode]["zeta"] == pytest.approx(theirs[mode]["zeta"], abs=0.03), mode
    assert abs(trim.thrust_fraction - point["thrust_fraction"]) <= 0.03
    assert compare(lin, trim, paper_A, paper_B, point["thrust_fraction"])["passed"]


def test_two_step_sizes_agree(calibrated):
    lin, _ = calibrated
    # central differences at h and h/2: the band is explained in cosim.analysis.linearize
    assert lin.consistent, lin.step_discrepancy
    assert np.allclose(lin.A, lin.A_half, rtol=1e-4, atol=1e-5)
    assert np.allclose(lin.B, lin.B_half, rtol=1e-4, atol=1e-5)


def test_linearization_predicts_a_small_flown_response(calibrated):
    """The A, B found by differences predict the airframe's 2 s response to a small elevator
    pulse."""
    lin, trim = calibrated
    from scipy.linalg import expm

    rate_hz, pulse_rad, seconds = 120, 0.002, 2.0
    with JSBSimPlant(rate_hz=rate_hz) as plant:
        plant.trim()
        u = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
        x_lin = np.zeros(4)
        Ad = expm(lin.A / rate_hz)
        Bd = np.linalg.solve(lin.A, (Ad - np.eye(4))) @ lin.B
        worst = 0.0
        for k in range(int(seconds * rate_hz)):
            cmd = u + np.array([pulse_rad if k < rate_hz // 2 else 0.0, 0.0, 0.0])
            plant.set_inputs(cmd)
            plant.step()
            y = plant.outputs()
            du = np.array([y[6], y[7], y[8]]) - u
            x_lin = Ad @ x_lin + Bd @ du
            x_nl = np.array(
                [y[0], y[1] - trim.vtas_mps, y[2] - trim.alpha_rad, y[3] - trim.theta_rad]
            )
            worst = max(worst, abs(x_nl[0] - x_lin[0]))
        peak_q = 0.6228 * pulse_rad * 0.5  # order of the pitch-rate excursion
        # nonlinearity and the one-frame position lag keep the match to a few % of the excursion
        assert worst < 0.1 * peak_q


def test_uncalibrated_variant_shows_the_mismatch(paper):
    lin, _ = _linearize("b747_ftc_uncalibrated")
    paper_A, _, _ = paper
    # the source's drag polar gives a dVdot/dalpha several times the paper's (issue 3: about 3x)
    assert lin.A[1, 2] > 2.0 * paper_A[1, 2]
    assert not entry_ok(lin.A[0, 0], paper_A[0, 0])  # pitch damping off by more than 10 %


def test_modes_recovers_known_second_order_pairs():
    def pair(wn, zeta):
        return np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])

    A = np.zeros((4, 4))
    A[:2, :2] = pair(1.3, 0.45)
    A[2:, 2:] = pair(0.09, 0.04)
    found = modes(A)
    assert found["short_period"]["wn_rad_s"] == pytest.approx(1.3, rel=1e-12)
    assert found["short_period"]["zeta"] == pytest.approx(0.45, rel=1e-12)
    assert found["phugoid"]["wn_rad_s"] == pytest.approx(0.09, rel=1e-12)
    assert found["phugoid"]["zeta"] == pytest.approx(0.04, rel=1e-10)


def test_entry_rule():
    assert entry_ok(1.09, 1.0) and not entry_ok(1.11, 1.0)  # 10 % band
    assert entry_ok(0.019, 0.0) and not entry_ok(0.021, 0.0)  # 0.02 band below 0.2
    assert entry_ok(-0.1756 + 0.019, -0.1756)


def test_cli_linearize_writes_the_contract_keys(tmp_path, capsys):
    out = tmp_path / "lin.json"
    assert cli_main(["linearize", "--json", str(out), "--strict"]) == 0
    data = json.loads(out.read_text())
    for key in ("A", "B", "state_names", "input_names", "paper_A", "paper_B", "trim"):
        assert key in data
    for key in (
        "mass_kg",
        "vtas_mps",
        "altitude_m",
        "alpha_rad",
        "theta_rad",
        "elevator_rad",
        "stabilizer_rad",
        "epr",
        "thrust_fraction",
    ):
        assert key in data["trim"]
    assert np.array(data["A"]).shape == (4, 4) and np.array(data["B"]).shape == (4, 3)
    printed = capsys.readouterr().out
    assert "short_period" in printed and "phugoid" in printed and "all tolerances met" in printed


def test_cli_trim_prints_the_trim_point(capsys):
    assert cli_main(["trim"]) == 0
    printed = capsys.readouterr().out
    for word in (
        "mass",
        "TAS",
        "altitude",
        "alpha",
        "theta",
        "elevator",
        "stabilizer",
        "EPR",
        "thrust",
    ):
        assert word in printed
