"""The LQR servo baseline (issue 13, item 2): the shipped system file is what the design step
writes, and, read back as the harness reads it, closes a stable loop on the paper's linearization
that tracks an FPA step with zero steady-state error.

The closed loops below are built from the file's A, B, C, D and the design-model file directly, not
from the design code's own matrices.

"""

import math
import tomllib

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from cosim import PROJECT_ROOT
from cosim.cli import main
from cosim.design.lqr import INPUTS, MAX_DEVIATION, OUTPUTS, design_lqr, system_record
from cosim.design.model import load_design_model

# Not in `make test-fast` (issue 22): the LQR design and its flights.
pytestmark = pytest.mark.slow

SHIPPED = PROJECT_ROOT / "controllers" / "lqr_servo.toml"
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def shipped():
    with open(SHIPPED, "rb") as fh:
        return tomllib.load(fh)


def _close(a, b, path=""):
    """Equal structure; numbers to 1e-9 relative (1e-12 absolute), everything else exactly."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == b or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), f"{path}: {a} != {b}"
    else:
        assert a == b, path


def test_shipped_file_is_what_the_design_step_writes(shipped):
    fresh = system_record(design_lqr())
    for rec in (fresh, shipped):
        rec["provenance"].pop("git_revision")
    _close(fresh, shipped)
    assert shipped["inputs"] == list(INPUTS) and shipped["outputs"] == list(OUTPUTS)
    assert shipped["time"] == "continuous"


def _loop(system):
    """Closed loop of the design model's plant (A_p, B_p; x = [q, V, alpha, theta]) with the
    controller as the harness flies it: w = [x, fpa_ref - fpa, vtas_ref - vtas] (deviations)."""
    model = load_design_model()
    A, B, C, D = (np.array(system[k], dtype=float) for k in ("A", "B", "C", "D"))
    assert system["inputs"] == [
        "q_rad_s",
        "vtas_mps",
        "alpha_rad",
        "theta_rad",
        "fpa_error_rad",
        "vtas_error_mps",
    ]
    n, k = model.A_p.shape[0], A.shape[0]
    # fpa = theta - alpha, vtas = V: the error rows of w are r - C_t x
    C_t = np.array([[0.0, 0.0, -1.0, 1.0], [0.0, 1.0, 0.0, 0.0]])
    W_x = np.vstack([np.eye(n), -C_t])  # w = W_x x + W_r r
    W_r = np.vstack([np.zeros((n, 2)), np.eye(2)])
    A_cl = np.block([[model.A_p + model.B_p @ D @ W_x, model.B_p @ C], [B @ W_x, A]])
    B_cl = np.vstack([model.B_p @ D @ W_r, B @ W_r])
    return A_cl, B_cl, C_t, model, (A, B, C, D), k


def test_closed_loop_on_the_design_model_is_stable(shipped):
    A_cl, _, _, model, (A, B, C, D), k = _loop(shipped)
    eig = np.linalg.eigvals(A_cl)
    assert eig.real.max() < 0
    recorded = np.array(
        [complex(re, im) for re, im in shipped["provenance"]["closed_loop_eigenvalues"]]
    )
    assert np.allclose(np.sort_complex(eig), np.sort_complex(recorded), rtol=1e-9, atol=1e-12)
    # As the harness flies it: the controller sampled by ZOH at 120 Hz, the plant continuous
    # (discretized exactly over the hold).
    dt, n = 1.0 / 120.0, model.A_p.shape[0]
    Ad, Bd = _zoh(A, B, dt)
    Ap, Bp = _zoh(model.A_p, model.B_p, dt)
    C_t = np.array([[0.0, 0.0, -1.0, 1.0], [0.0, 1.0, 0.0, 0.0]])
    W_x = np.vstack([np.eye(n), -C_t])
    M = np.block([[Ap + Bp @ D @ W_x, Bp @ C], [Bd @ W_x, Ad]])
    assert np.abs(np.linalg.eigvals(M)).max() < 1.0


def _zoh(A, B, dt):
    n, m = B.shape
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return E[:n, :n], E[:n, n:]


def test_one_degree_fpa_step_on_the_linear_model_has_no_steady_state_error(shipped):
    A_cl, B_cl, C_t, model, _, k = _loop(shipped)
    n = model.A_p.shape[0]
    r = np.array([1.0 * DEG, 0.0])
    slowest = -np.linalg.eigvals(A_cl).real.max()
    t_end = 25.0 / slowest  # e^-25 of the slowest mode left
    sol = solve_ivp(
        lambda t, z: A_cl @ z + B_cl @ r,
        (0.0, t_end),
        np.zeros(n + k),
        method="LSODA",
        rtol=1e-10,
        atol=1e-13,
        dense_output=True,
    )
    assert sol.success
    y = C_t @ sol.y[:n]
    fpa_deg, vtas = y[0] / DEG, y[1]
    assert abs(fpa_deg[-1] - 1.0) < 1e-6 and abs(vtas[-1]) < 1e-6
    # the equilibrium itself: integral action leaves no error (not just a small one)
    z_ss = -np.linalg.solve(A_cl, B_cl @ r)
    assert np.allclose(C_t @ z_ss[:n], r, rtol=0, atol=1e-14)
    # a servo, not a slow drift: within 2 % of the step by 4 time constants of the slowest mode
    t_settle = 4.0 / slowest
    assert abs(C_t[0] @ sol.sol(t_settle)[:n] / DEG - 1.0) < 0.02


def test_stabilizer_share_stays_below_its_rate_ratio():
    # The stabilizer penalty's stated purpose: for every state, the stabilizer gain is below the
    # elevator's by more than their rate ratio (1 deg/s jackscrew against the elevator's 37 deg/s).
    servo = design_lqr()
    ratio = np.abs(servo.K[1]) / np.maximum(np.abs(servo.K[0]), 1e-300)
    assert ratio.max() < 1.0 / 37.0
    assert MAX_DEVIATION["stabilizer_rad"] < MAX_DEVIATION["elevator_rad"]


def test_design_law_lqr_writes_the_system_file(tmp_path, shipped, capsys):
    out = tmp_path / "lqr.toml"
    assert main(["design", "--law", "lqr", "--out", str(out)]) == 0
    with open(out, "rb") as fh:
        written = tomllib.load(fh)
    _close(
        {k: v for k, v in written.items() if k != "provenance"},
        {k: v for k, v in shipped.items() if k != "provenance"},
    )
    assert "closed-loop eigenvalues" in capsys.readouterr().out
    assert not [p for p in tmp_path.iterdir() if p.name != "lqr.toml"]  # atomic: no temporary left


@pytest.mark.parametrize(
    "args",
    [
        ["--out", "{dir}"],
        ["--gains", "paper", "--out", "{dir}/x.toml"],
        ["--allocation-weights", "1", "0.1", "--out", "{dir}/x.toml"],
    ],
)
def test_design_law_lqr_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args):
    args = [a.format(dir=tmp_path) for a in args]
    before = sorted(tmp_path.iterdir())
    assert main(["design", "--law", "lqr", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("InputError: ")
    assert sorted(tmp_path.iterdir()) == before
