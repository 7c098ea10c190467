"""The design pipeline, checked equation by equation through the properties each must have.

Budget: under 30 s for this file and test_design_cli.py together (two builds, shared by module
fixtures; each synthesis is about a dozen small SDP solves).
"""

import json

import numpy as np
import pytest
import scipy.linalg as sla

from cosim.design import build_design
from cosim.design.artifact import load_artifact, save_artifact
from cosim.design.linalg import hinf_norm, rosenbrock
from cosim.design.lmi import (
    MARGIN,
    Synthesis,
    lmi_matrices,
    lqr_cross_check,
    solution_from_artifact,
)
from cosim.design.model import (
    DEFAULT_MODEL_PATH,
    augment,
    design_coordinates,
    load_design_model,
    to_design,
)
from cosim.design.robustness import closed_loop, phi
from cosim.design.uio import build_observer, canonical_N, gain_G, normalise_E, x1_from_blocks

# Floating-point identities on O(1) matrices of size 5: a few hundred ulps.
EXACT = 1e-12

CONTRACT_KEYS = (
    "gains",
    "A",
    "B",
    "C",
    "B_r",
    "C_c",
    "B_v",
    "B2",
    "state_names",
    "output_names",
    "G",
    "H",
    "E",
    "L1",
    "L",
    "A0",
    "F",
    "L_r",
    "gamma_a",
    "gamma_2",
    "small_gain_product",
    "invariant_zeros",
    "observer_zeros",
    "assumptions",
    "solver",
    "coordinates",
    "autothrottle",
    "ism",
    "x0_obs",
    "adaptive",
    "A_p",
    "B_p",
    "C_p",
    "A_delta",
    "provenance",
)


@pytest.fixture(scope="module")
def paper():
    return build_design("paper")


@pytest.fixture(scope="module")
def synthesized():
    return build_design("synthesized")


@pytest.fixture(scope="module", params=["paper", "synthesized"])
def design(request, paper, synthesized):
    return {"paper": paper, "synthesized": synthesized}[request.param]


@pytest.fixture(scope="module")
def plant():
    model = load_design_model()
    phys = augment(model)
    coords = design_coordinates(model, phys)
    return model, phys, coords, to_design(phys, coords, model.A_delta, model.l)


def test_contract_keys_present(design):
    missing = [k for k in CONTRACT_KEYS if k not in design.data]
    assert not missing
    for k in ("T_x", "T_y", "T_u"):
        assert k in design["coordinates"]
    for k in ("P0", "p0", "m0", "m1", "delta_a", "lambda_0", "eta", "norm_GC", "norm_GCA"):
        assert k in design["adaptive"]


def test_B2_B2T_is_identity(design):
    B2 = design["B2"]
    assert np.allclose(B2 @ B2.T, np.eye(B2.shape[0]), atol=EXACT)
    # B2 is the last l rows of B and B_v = [B1 B2ᵀ; I] (8)
    l = B2.shape[0]
    assert np.allclose(design["B"][-l:], B2, atol=0)
    assert np.allclose(design["B_v"], np.vstack([design["B"][:-l] @ B2.T, np.eye(l)]), atol=EXACT)


def test_l_channel_is_pitch_rate_and_coordinates_map_physical(design, plant):
    model, phys, coords, _ = plant
    assert design["coordinates"]["channel_states"] == ["q_rad_s"]
    T_x = design["coordinates"]["T_x"]
    Ti = np.linalg.inv(T_x)
    # Back in physical coordinates the matrices are (62) as built from A_p, B_p, Kp, Ki.
    assert np.allclose(Ti @ design["A"] @ T_x, phys.A, atol=EXACT)
    assert np.allclose(Ti @ design["B"], phys.B, atol=EXACT)
    assert np.allclose(design["C"] @ T_x, phys.C, atol=EXACT)
    # (62)'s first row: d x_r/dt = r1 - V, and the speed column of A carries -Be Kp.
    A_phys = Ti @ design["A"] @ T_x
    assert np.allclose(A_phys[0], np.r_[0.0, -model.C_1[0]], atol=EXACT)


def test_uio_decouples_the_unknown_input(design):
    H, C, B = design["H"], design["C"], design["B"]
    assert np.allclose((np.eye(H.shape[0]) - H @ C) @ B, 0.0, atol=EXACT)


def test_G_has_the_pseudo_inverse_property(design):
    G, C, B, B2 = design["G"], design["C"], design["B"], design["B2"]
    assert np.allclose(G @ C @ B, B2, atol=EXACT)
    assert np.allclose(G @ C @ design["B_v"], np.eye(B2.shape[0]), atol=EXACT)


def test_E_C_B_is_identity(paper, synthesized):
    # The printed E and B_p have four decimals; entries of E up to 12.4 make E C B deviate by up
    # to 5e-5 * (sum|E_i.| + sum|(CB)_.j|) ~ 1.5e-3 from I.
    ecb = paper["E"] @ paper["C"] @ paper["B"]
    assert np.allclose(ecb, np.eye(2), atol=1.5e-3)
    # The synthesized set normalises E so that (41) holds exactly.
    assert np.allclose(
        synthesized["E"] @ synthesized["C"] @ synthesized["B"], np.eye(2), atol=EXACT
    )


def test_observer_gains_and_A0_hurwitz(design):
    A, C, H = design["A"], design["C"], design["H"]
    A_h = A - H @ C @ A
    # the same formulas as the pipeline on the same inputs; entries up to ~6e2, so relative 1e-12
    big = 1e-12 * max(1.0, np.abs(design["L1"]).max())
    assert np.allclose(design["L1"], design["beta"] * design["B"] @ design["E"], atol=big)  # (40)
    assert np.allclose(design["A0"], A_h - design["L1"] @ C, atol=big)  # (13)
    assert np.allclose(
        design["L"], design["L1"] + design["A0"] @ H, atol=big * 10
    )  # (14), one more product
    assert np.max(np.linalg.eigvals(design["A0"]).real) < 0


def test_error_dynamics_are_decoupled_from_the_input(design):
    # (15) with A_delta = 0: with z' = A0 z + L y and x^ = z + H y,
    # x^' - x' = A0 x^ + (L C + H C A - A0 H C - A) x + (H C B - B) u, which is A0 (x^ - x) for
    # every u exactly when the x coefficient is -A0 and H C B = B.
    A, B, C, A0, L, H = (design[k] for k in ("A", "B", "C", "A0", "L", "H"))
    n = A.shape[0]
    coeff_x = A0 @ (np.eye(n) - H @ C) + L @ C + H @ C @ A
    assert np.allclose(
        coeff_x, A, atol=1e-10
    )  # terms of size |L| ~ 6e2 cancel; rounding ~1e-13 x 6e2
    assert np.allclose(H @ C @ B, B, atol=EXACT)


def test_invariant_zeros_drop_the_rank_of_the_system_matrix(design):
    A, B, C = design["A"], design["B"], design["C"]
    zeros = [complex(re, im) for re, im in design["invariant_zeros"]]
    assert zeros and all(z.real < 0 for z in zeros)
    for z in zeros:
        s = np.linalg.svd(rosenbrock(A, B, C, z), compute_uv=False)
        assert s[-1] < 1e-8 * s[0]  # rank deficient to rounding
    # a generic point keeps full column rank: its relative sigma_min (~6e-4 here) is orders of
    # magnitude above the zeros' (< 1e-8), so 1e-5 separates the two cases with room either side
    s = np.linalg.svd(rosenbrock(A, B, C, 0.3 + 0.1j), compute_uv=False)
    assert s[-1] > 1e-5 * s[0]


def test_observer_zeros_are_the_zero_dynamics_of_the_canonical_form(design):
    A, B, C, H, E = (design[k] for k in ("A", "B", "C", "H", "E"))
    A_h = A - H @ C @ A
    En = normalise_E(E, C, B)
    N = canonical_N(B, En @ C)
    k = A.shape[0] - B.shape[1]
    A11 = (N @ A_h @ np.linalg.inv(N))[:k, :k]
    zeros = np.array([complex(re, im) for re, im in design["observer_zeros"]])
    # the double zero at -1 is sensitive (perturbation ~ sqrt(eps) ~ 1e-8); 1e-6 leaves room for
    # that
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A11)), np.sort_complex(zeros), atol=1e-6)
    assert np.all(zeros.real < 0)
    # the plant's invariant zero is among them (an unobservable mode of (C, A_h))
    z_inv = complex(*design["invariant_zeros"][0])
    assert np.min(np.abs(zeros - z_inv)) < 1e-6


def test_canonical_coordinates_give_P_B_equal_EC_transpose(plant):
    model, _, _, dp = plant
    En = normalise_E(model.E, dp.C, dp.B)
    N = canonical_N(dp.B, En @ dp.C)
    rng = np.random.default_rng(7)
    k = dp.A.shape[0] - dp.B.shape[1]
    M = rng.standard_normal((k, k))
    P1 = M @ M.T + k * np.eye(k)
    P = N.T @ sla.block_diag(P1, np.eye(dp.B.shape[1])) @ N
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.allclose(
        P @ dp.B, (En @ dp.C).T, atol=1e-10
    )  # entries of P ~1e2: rounding ~1e-13 relative


def test_lmi_solution_satisfies_the_inequalities(synthesized, plant):
    model, _, coords, dp = plant
    assert (
        synthesized["solver"]["name"] == "CLARABEL" and synthesized["solver"]["status"] == "optimal"
    )
    # The returned solution, checked through matrices rebuilt from F and beta (A0 = A_h - beta B E C
    # itself, not the solver's affine substitution of (41)).
    s = solution_from_artifact(synthesized["lmi_solution"], synthesized["F"])
    Ti = np.linalg.inv(coords.T_x)
    Q = Ti.T @ model.Q @ Ti
    E = synthesized["E"]
    # F = Y X2^-1 recomputed from the stored blocks: X2 is well conditioned, 1e-9 is rounding
    assert np.isclose(s.beta, synthesized["beta"]) and np.allclose(
        s.F, s.Y @ np.linalg.inv(s.X2), atol=1e-9
    )
    for name, M in lmi_matrices(dp, synthesized["G"], E, Q, model.R, s).items():
        assert np.allclose(
            M, M.T, atol=1e-9
        )  # built from products of O(10) matrices: rounding only
        # imposed as M <= -MARGIN I; half the margin leaves room for the solver's ~1e-8 tolerance
        assert np.linalg.eigvalsh(M).max() < -0.5 * MARGIN, name
    for X in (s.X1, s.X2, s.X11):
        assert np.linalg.eigvalsh(X).min() > 0
    assert s.beta > 0 and s.kappa > 0
    # (41): kappa X1^-1 has the structure N^T diag(P1, I) N, so (kappa X1^-1) B = (EC)ᵀ; the
    # solver's ~1e-8 accuracy on X11 is amplified by inverting X1 (condition ~1e3 here)
    assert np.allclose(s.X1, x1_from_blocks(s.N, s.X11, s.kappa * np.eye(2)), atol=1e-12)
    P = s.kappa * np.linalg.inv(s.X1)
    assert np.allclose(P @ dp.B, (E @ dp.C).T, atol=1e-6 * np.abs(P).max())
    # (43): Z > X2^-1
    assert np.linalg.eigvalsh(s.Z - np.linalg.inv(s.X2)).min() > 0
    # the Bounded Real Lemma certificate bounds the true H-infinity norm
    assert synthesized["gamma_2"] <= s.gamma_2 * (1 + 1e-6)  # hinf_norm's bisection stops at 1e-6


def test_lqr_lmi_matches_control_lqr(synthesized, plant):
    # (42)-(43) alone are the LQR problem; the margin 1e-6 on O(1) LMIs moves the optimum by
    # about that relative amount, so 1e-3 of ||K|| is ample and still catches a wrong reading.
    model, _, coords, dp = plant
    Ti = np.linalg.inv(coords.T_x)
    K, _, _ = lqr_cross_check(dp, Ti.T @ model.Q @ Ti, model.R)
    F_lmi = np.asarray(synthesized["solver"]["synthesis"]["F_lqr_lmi"])
    assert np.allclose(F_lmi, K, atol=1e-3 * np.linalg.norm(K))
    assert np.allclose(synthesized["lqr"]["K"], K, atol=EXACT)


def test_closed_loop_sliding_dynamics_are_stable(design):
    A, B_v, F, G, C = (design[k] for k in ("A", "B_v", "F", "G", "C"))
    eig = np.linalg.eigvals(A - B_v @ F - B_v @ G @ C @ A)
    assert np.max(eig.real) < 0
    # the same eigenvalues computed twice from the same matrices: rounding only
    assert np.allclose(
        sorted(eig.real), sorted(np.array(design["closed_loop_eigenvalues"])[:, 0]), atol=1e-9
    )


def test_L_r_gives_unit_steady_state_tracking(design):
    A, B_v, F, G, C, C_c, L_r = (design[k] for k in ("A", "B_v", "F", "G", "C", "C_c", "L_r"))
    Acl = A - B_v @ F - B_v @ G @ C @ A
    # steady state of x' = Acl x + B_v L_r r2 is x = -Acl^-1 B_v L_r r2; then y_c = r2 (63)
    # a 5x5 solve with condition ~1e2: rounding ~1e-14, far inside 1e-10
    assert np.allclose(C_c @ (-np.linalg.solve(Acl, B_v @ L_r)), np.eye(C_c.shape[0]), atol=1e-10)


def test_gamma_2_is_the_h_infinity_norm(design, plant):
    _, _, _, dp = plant
    obs = build_observer(design["A"], design["B"], design["C"], design["E"], design["beta"])
    Aa, Ba, Ca, _ = closed_loop(dp, obs, design["G"], design["F"])
    assert np.max(np.linalg.eigvals(Aa).real) < 0
    # a dense sweep can only find values at or below the norm; the peak is found within 1e-3
    w = np.concatenate([[0.0], np.logspace(-3, 3, 3000)])
    sweep = max(
        np.linalg.svd(
            Ca @ np.linalg.solve(1j * x * np.eye(Aa.shape[0]) - Aa, Ba), compute_uv=False
        )[0]
        for x in w
    )
    assert sweep <= design["gamma_2"] * (1 + 1e-6)  # 1e-6: hinf_norm's bisection tolerance
    assert design["gamma_2"] <= sweep * (1 + 1e-3)
    assert np.isclose(
        design["small_gain_product"], design["gamma_2"] * design["gamma_a"], rtol=EXACT
    )
    assert design["proposition_1_holds"] == (design["small_gain_product"] < 1)


def test_hinf_norm_on_a_known_system():
    # first-order lag k/(s + a): the norm is k/a at s = 0
    g, w = hinf_norm(np.array([[-2.0]]), np.array([[3.0]]), np.array([[1.0]]))
    assert abs(g - 1.5) < 1.5e-5  # bisection stops at relative 1e-6; 1e-5 is comfortably above
    # lightly damped mode: peak k/(2 zeta wn^2)... checked against a fine sweep
    wn, zeta = 2.0, 0.05
    A = np.array([[0.0, 1.0], [-(wn**2), -2 * zeta * wn]])
    B, C = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    g, w = hinf_norm(A, B, C)
    ws = np.linspace(1.5, 2.5, 200001)
    ref = max(abs(1.0 / (wn**2 - x**2 + 2j * zeta * wn * x)) for x in ws)
    assert abs(g - ref) < 1e-4 * ref


def test_gamma_a_is_an_upper_bound_over_effectiveness(design, plant):
    _, _, _, dp = plant
    rng = np.random.default_rng(3)
    GCAd = design["G"] @ dp.C @ dp.A_delta
    for w in rng.uniform(0.0, 1.0, size=(200, 2)):
        P = phi(dp, w)
        block = max(
            np.linalg.norm(dp.A_delta, 2), np.linalg.norm(P, 2), np.linalg.norm(P @ GCAd, 2)
        )
        assert block <= design["gamma_a"] + 1e-12  # same formulas as the search: rounding only
    # the total failure of one surface gives the largest Phi: ||Phi|| there equals the search's max
    search = design["gamma_a_search"]
    at_vertex = max(np.linalg.norm(phi(dp, w), 2) for w in ([1.0, 0.0], [0.0, 1.0]))
    # Phi depends only on the ratio of the w_i, so grid points on an edge give the vertex value
    assert np.isclose(search["max_norm_Phi"], at_vertex, rtol=1e-9)


def test_P0_solves_the_lyapunov_equation(design):
    A0, P0 = design["A0"], design["adaptive"]["P0"]
    assert np.allclose(
        A0.T @ P0 + P0 @ A0, -np.eye(A0.shape[0]), atol=1e-9
    )  # |A0| ~ 50, |P0| ~ 1: rounding
    assert np.linalg.eigvalsh(P0).min() > 0
    ad = design["adaptive"]
    assert ad["condition_49_holds"] and 0 < ad["mu_0"] < ad["mu_0_max"] < 1
    assert ad["m0"] > 0 and ad["m1"] > 0 and 0 < ad["lambda_0"] < 1
    assert ad["delta_a"] > np.linalg.norm(design["A_delta_design"], 2)


def test_paper_set_uses_the_printed_F_on_physical_coordinates(paper, plant):
    model = plant[0]
    F_phys = paper["F"] @ paper["coordinates"]["T_x"]
    assert np.allclose(F_phys, np.atleast_2d(model.printed["F"]), atol=EXACT)


def test_comparison_table_marks_what_did_not_reproduce(synthesized):
    rows = {r["key"]: r for r in synthesized.table}
    # every row has a verdict field and names the figure
    assert all(set(r) >= {"figure", "paper", "computed", "match"} for r in rows.values())
    # G is reproduced from the data; its verdict follows from the numbers in the row
    assert rows["G"]["match"] is True
    assert rows["proposition_1"]["match"] == synthesized["proposition_1_holds"]


def test_artifact_round_trip(tmp_path, synthesized):
    path = tmp_path / "design.json"
    save_artifact(synthesized, path)
    assert not list(tmp_path.glob(".*.tmp"))  # atomic: no temporary left behind
    loaded = load_artifact(path)
    for key in (
        "A",
        "B",
        "C",
        "B_v",
        "B2",
        "G",
        "H",
        "E",
        "L1",
        "L",
        "A0",
        "F",
        "L_r",
        "x0_obs",
        "A_p",
    ):
        assert isinstance(loaded[key], np.ndarray)
        assert np.array_equal(loaded[key], np.asarray(synthesized[key], dtype=float)), key
    assert np.array_equal(loaded["coordinates"]["T_x"], synthesized["coordinates"]["T_x"])
    assert np.array_equal(loaded["adaptive"]["P0"], synthesized["adaptive"]["P0"])
    assert np.array_equal(loaded["lmi_solution"]["X1"], synthesized["lmi_solution"]["X1"])
    assert loaded["gamma_2"] == synthesized["gamma_2"]
    assert loaded["assumptions"]["A1"] is True
    # plain JSON: no numpy types left after to_dict
    json.dumps(synthesized.to_dict(), allow_nan=False)


@pytest.mark.slow  # issue 22: not in make test-fast
def test_min_gamma_sdp_agrees_with_the_feasibility_bisection(synthesized, plant):
    from cosim.design.pipeline import GAMMA_BISECTION_RTOL, _bisect

    model, _, coords, dp = plant
    Ti = np.linalg.inv(coords.T_x)
    args = (dp, synthesized["G"], synthesized["E"], Ti.T @ model.Q @ Ti, model.R)
    status, g_min = Synthesis(*args, gamma_free=True).smallest_gamma_2()
    assert status == "optimal"
    assert g_min == synthesized["solver"]["synthesis"]["smallest_feasible_gamma_2"]
    feas = Synthesis(*args)
    # The optimum's dual bounds gamma_2 from below: 2 % under it (far beyond the solver's ~1e-8
    # gap) the feasibility problem must not be solved.
    assert feas.status(0.98 * g_min) != "optimal"
    # The bisection brackets the smallest gamma_2 CLARABEL solves to GAMMA_BISECTION_RTOL; that
    # value cannot lie below the certified infimum (1e-6: the solver's relative gap, with room),
    # and CLARABEL solves the feasibility problem just above it, so the bracket closes within a
    # step of it.
    trail = []
    g_bisect = _bisect(feas, synthesized["gamma_2_bound"], trail)
    assert g_min * (1 - 1e-6) <= g_bisect <= g_min * (1 + 2 * GAMMA_BISECTION_RTOL)


@pytest.mark.slow  # issue 22: not in make test-fast
def test_background_status_is_the_status(synthesized, plant):
    # The pipeline solves the feasibility checks and the SCS second opinion in a background thread
    # on data compiled in the calling thread: the same status as solving in place.
    model, _, coords, dp = plant
    Ti = np.linalg.inv(coords.T_x)
    args = (dp, synthesized["G"], synthesized["E"], Ti.T @ model.Q @ Ti, model.R)
    feas = Synthesis(*args)
    g_ok, g_bound = (
        1.05 * synthesized["solver"]["synthesis"]["smallest_feasible_gamma_2"],
        synthesized["gamma_2_bound"],
    )
    pending = [
        feas.start_status(g_ok),
        feas.start_status(g_bound),
        feas.start_status(g_bound, solver="SCS"),
    ]
    got = [job.result() for job in pending]
    assert got == [feas.status(g_ok), feas.status(g_bound), feas.status(g_bound, solver="SCS")]
    assert got[0] == "optimal" and got[2] == "infeasible"
    assert got[1] == synthesized["solver"]["synthesis"]["status_at_bound"]


def test_inaccurate_solutions_are_refused(plant, monkeypatch):
    model, _, coords, dp = plant
    Ti = np.linalg.inv(coords.T_x)
    synth = Synthesis(
        dp,
        gain_G(dp.B2, dp.C, dp.B),
        normalise_E(model.E, dp.C, dp.B),
        Ti.T @ model.Q @ Ti,
        model.R,
        include_37=False,
    )

    class Inaccurate:
        status = "optimal_inaccurate"  # in cvxpy's SOLUTION_PRESENT, but not accepted here
        value = 0.0

        def solve(self, **kwargs):
            return 0.0

    monkeypatch.setattr(synth, "problem", Inaccurate())
    status, sol = synth.solve(10.0)
    assert status == "optimal_inaccurate" and sol is None


def test_uncontrollable_pair_fails_A1(plant):
    from types import SimpleNamespace

    from cosim.design.assumptions import check_assumptions
    from cosim.infra.errors import DesignModelError

    _, _, _, dp = plant
    bad = SimpleNamespace(A=dp.A, B=dp.B, C=dp.C, B_v=np.zeros_like(dp.B_v))
    with pytest.raises(DesignModelError) as err:
        check_assumptions(bad, "model.toml")
    assert "assumptions.A1" in str(err.value) and "PBH margin" in str(err.value)


def test_cache_gives_independent_copies_and_follows_the_file(tmp_path):
    first = build_design("paper")
    first.data["F"][0, 0] = 99.0  # mutating a result must not leak into the next
    assert build_design("paper")["F"][0, 0] != 99.0
    model = tmp_path / "model.toml"
    text = DEFAULT_MODEL_PATH.read_text(encoding="utf-8")
    model.write_text(text, encoding="utf-8")
    assert build_design("paper", model_path=model)["ism"]["rho"] == 2.0
    model.write_text(text.replace("rho = 2.0", "rho = 3.0"), encoding="utf-8")
    assert build_design("paper", model_path=model)["ism"]["rho"] == 3.0
