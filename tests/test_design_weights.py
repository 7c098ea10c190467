"""Weighted fixed allocation (issue 13, item 3): the paper's allocation on an input-weighted B.

u_phys = W^(1/2) u~ with W = diag(w_elevator, w_stabilizer); B2 B2ᵀ = I for u~. W = I must give the
unweighted artifact exactly; a weighted design must be what the runtime controller flies unchanged.

Budget: three syntheses (two with W = I for the byte comparison, one weighted, shared by the
module).
"""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.cli import main
from cosim.controllers.ism_uio import IsmUioController
from cosim.design import build_design
from cosim.design import lmi as lmi_mod
from cosim.design.model import augment, load_design_model
from cosim.design.uio import build_observer
from cosim.design.weights import allocation_split, design_key, normalise_allocation_weights
from cosim.infra.errors import InputError, ScenarioError

# Not in `make test-fast` (issue 22): weighted syntheses.
pytestmark = pytest.mark.slow

WEIGHTS = [1.0, 0.1]
TRIM = SimpleNamespace(
    mass_kg=263000.0,
    vtas_mps=92.6,
    altitude_m=600.0,
    alpha_rad=0.071,
    theta_rad=0.071,
    fpa_rad=0.0,
    elevator_rad=-0.012,
    stabilizer_rad=0.031,
    epr=1.21,
)


@pytest.fixture(scope="module")
def weighted():
    return build_design("synthesized", allocation_weights=WEIGHTS)


@pytest.mark.parametrize("gains", ["paper", "synthesized"])
def test_unit_weights_give_the_unweighted_artifact_byte_for_byte(gains, monkeypatch):
    # The solver's wall time is the one entry that differs from build to build: freeze the clock.
    monkeypatch.setattr(lmi_mod.time, "perf_counter", lambda: 0.0)
    plain = json.dumps(build_design(gains, use_cache=False).to_dict(), allow_nan=False)
    unit = json.dumps(
        build_design(gains, allocation_weights=[1, 1], use_cache=False).to_dict(), allow_nan=False
    )
    assert unit == plain
    assert "allocation_weights" not in json.loads(plain)


def test_weighted_design_keeps_the_fixed_allocation_on_the_weighted_inputs(weighted):
    d = weighted
    assert d["allocation_weights"] == WEIGHTS
    T_u = d["coordinates"]["T_u"]
    assert np.array_equal(T_u, np.diag(np.sqrt(WEIGHTS)))
    assert np.allclose(d["B2"] @ d["B2"].T, np.eye(1), atol=1e-12)  # (6) for u~
    # Back in physical coordinates, B is the unweighted plant's: B_design = T_x B_phys T_u.
    phys = augment(load_design_model())
    Ti = np.linalg.inv(d["coordinates"]["T_x"])
    assert np.allclose(Ti @ d["B"] @ np.linalg.inv(T_u), phys.B, atol=1e-12)
    # E is the printed E for u~ (normalised): E C B = I exactly for the weighted B.
    assert np.allclose(d["E"] @ d["C"] @ d["B"], np.eye(2), atol=1e-12)
    rows = {r["key"]: r for r in weighted.table}
    assert rows["ECB"]["match"] is True and rows["allocation"]["computed"] == "[1.0000 0.1000]"


def test_weighting_moves_the_virtual_control_off_the_stabilizer(weighted):
    unit = allocation_split(build_design("paper"))["fraction"]["stabilizer_rad"]
    split = allocation_split(weighted)
    # l = 1: u = W^(1/2) B2ᵀ v is proportional to W B_qᵀ, B_q the pitch-rate row of B_p's surfaces.
    model = load_design_model()
    b_q = model.B_p[model.plant_state_names.index("q_rad_s"), :2]
    expected = np.abs(np.array(WEIGHTS) * b_q) / np.linalg.norm(np.array(WEIGHTS) * b_q)
    assert np.allclose(
        [split["fraction"]["elevator_rad"], split["fraction"]["stabilizer_rad"]],
        expected,
        rtol=1e-12,
    )
    assert 0.90 < unit < 0.92  # the paper's allocation: ~0.91 to the stabilizer
    assert split["fraction"]["stabilizer_rad"] < 0.25 < 0.95 < split["fraction"]["elevator_rad"]


def test_weighted_observer_is_the_same_observer_in_physical_coordinates(weighted):
    # H, A_h and L1 = beta B E do not depend on a scaling of the inputs when E is scaled inversely.
    plain = build_design("paper")
    phys = []
    for d in (plain, weighted):
        obs = build_observer(
            d["A"],
            d["B"],
            d["C"],
            d["E"] if d is weighted else np.linalg.solve(d["E"] @ d["C"] @ d["B"], d["E"]),
            50.0,
        )
        T_x = d["coordinates"]["T_x"]
        phys.append(np.linalg.inv(T_x) @ obs.A0 @ T_x)
    assert np.allclose(phys[0], phys[1], rtol=0, atol=1e-9 * np.abs(phys[0]).max())


def test_weighted_design_is_stable_and_flown_unchanged_by_the_runtime_controller(weighted):
    d = weighted.to_dict()
    assert max(re for re, _ in d["closed_loop_eigenvalues"]) < 0
    assert max(re for re, _ in d["augmented_eigenvalues"]) < 0
    ctrl = IsmUioController.from_design(d, TRIM, 60, mode="linear")
    u_per_v = np.array([v[0] for v in allocation_split(weighted)["u_per_v"].values()])
    y = np.array([0.01, TRIM.vtas_mps + 0.5, TRIM.theta_rad + 0.02])
    x = ctrl.initial_state(y)
    for k in range(5):
        x, out = ctrl.step(k / 60, x, y, 0.02)
    du = out.u[:2] - np.array([TRIM.elevator_rad, TRIM.stabilizer_rad])
    # u - u_trim = T_u B2ᵀ v: the surfaces move in the weighted allocation's proportion
    assert np.linalg.norm(du) > 1e-4
    assert np.allclose(
        du / np.linalg.norm(du),
        np.sign(du @ u_per_v) * u_per_v / np.linalg.norm(u_per_v),
        atol=1e-12,
    )


def test_paper_gains_are_refused_with_weights():
    with pytest.raises(InputError) as err:
        build_design("paper", allocation_weights=WEIGHTS)
    assert "allocation_weights" in str(err.value) and "W = I" in str(err.value)
    # W = I is the paper's case: allowed
    assert normalise_allocation_weights([1, 1.0], gains="paper") is None


@pytest.mark.parametrize(
    "bad",
    [
        [0.0, 1.0],
        [1.0, -0.1],
        [1.0],
        [1.0, 1.0, 1.0],
        [float("nan"), 1.0],
        [float("inf"), 1.0],
        "11",
        [True, 1.0],
        [1.0, "x"],
    ],
)
def test_bad_weights_are_one_line_naming_source_and_key(bad):
    with pytest.raises(ScenarioError) as err:
        normalise_allocation_weights(
            bad, source="s.toml", key="controller.allocation_weights", error=ScenarioError
        )
    assert str(err.value).startswith("s.toml: controller.allocation_weights: ")
    assert "\n" not in str(err.value)


def test_design_key_is_hashable_and_names_the_design():
    keys = {
        design_key("synthesized"),
        design_key("synthesized", allocation_weights=[1, 1]),
        design_key("synthesized", allocation_weights=(1.0, 0.1)),
        design_key("synthesized", allocation_weights=[1, 0.1]),
    }
    assert len(keys) == 2  # W = I is None; [1, 0.1] == (1.0, 0.1)
    assert design_key("paper")[3] is None and design_key(
        "synthesized", allocation_weights=[1, 0.1]
    )[3] == (1.0, 0.1)


def test_weighted_design_is_cached_per_weights(weighted):
    again = build_design("synthesized", allocation_weights=(1.0, 0.1))
    assert again.data is not weighted.data and np.array_equal(again["F"], weighted["F"])
    assert not np.array_equal(build_design("synthesized")["F"], weighted["F"])


def test_design_command_writes_the_weighted_artifact(tmp_path, capsys, weighted):
    out = tmp_path / "weighted.json"
    assert main(["design", "--allocation-weights", "1", "0.1", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["allocation_weights"] == WEIGHTS and data["gains"] == "synthesized"
    assert data["F"] == json.loads(json.dumps(weighted.to_dict()))["F"]
    printed = capsys.readouterr().out
    assert "paper gain set: not built" in printed and "stabilizer_rad 0.213" in printed


def test_design_command_refuses_paper_gains_with_weights(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert (
        main(["design", "--gains", "paper", "--allocation-weights", "1", "0.1", "--out", str(out)])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allocation-weights" in err[0] and "W = I" in err[0]
    assert not out.exists()
