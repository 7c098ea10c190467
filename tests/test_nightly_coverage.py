"""Flown faults against the design's fault set D of Proposition 2, on the real paper design."""

import numpy as np
import pytest

from cosim.analysis.coverage import fault_coverage, fault_k
from cosim.config.scenario import FaultSpec


@pytest.fixture(scope="module")
def design():
    from cosim.design import build_design

    return build_design(gains="paper").to_dict()


def test_single_surface_failure_gives_that_column_squared(design):
    b2 = np.atleast_2d(np.asarray(design["B2"], dtype=float))
    jam = fault_coverage(design, [FaultSpec(kind="jam", start_s=1.0, surface="elevator")])
    runaway = fault_coverage(
        design, [FaultSpec(kind="runaway", start_s=1.0, surface="stabilizer", rate_deg_s=1.0)]
    )
    # l = 1 (one controlled output), so B2 K B2^T is the scalar sum of k_i * b_i^2
    assert jam["lambda_max"] == pytest.approx(b2[0, 0] ** 2, rel=1e-12)
    assert runaway["lambda_max"] == pytest.approx(b2[0, 1] ** 2, rel=1e-12)
    # B2 B2^T = I (the paper's scaling), so losing both surfaces reaches lambda_max = 1, outside any
    # D
    both = fault_coverage(
        design,
        [
            FaultSpec(kind="jam", start_s=1.0, surface="elevator"),
            FaultSpec(kind="hardover", start_s=2.0, surface="stabilizer", stop="max"),
        ],
    )
    assert both["lambda_max"] == pytest.approx(1.0, rel=1e-9)
    if both["lambda_0"] is not None:
        assert both["inside_D"] is False


def test_loss_of_effectiveness_maps_to_one_minus_k(design):
    k, _ = fault_k(
        FaultSpec(
            kind="loss_of_effectiveness", start_s=1.0, surface="stabilizer", effectiveness=0.5
        )
    )
    assert k == pytest.approx(0.5)
    half = fault_coverage(
        design,
        [
            FaultSpec(
                kind="loss_of_effectiveness", start_s=1.0, surface="stabilizer", effectiveness=0.5
            )
        ],
    )
    full = fault_coverage(design, [FaultSpec(kind="jam", start_s=1.0, surface="stabilizer")])
    assert half["lambda_max"] == pytest.approx(0.5 * full["lambda_max"], rel=1e-12)


def test_robustness_figures_and_damage_are_reported(design):
    cov = fault_coverage(
        design, [FaultSpec(kind="airframe_damage", start_s=1.0, damage_fraction=0.2)]
    )
    assert cov["gamma_a"] == pytest.approx(design["gamma_a"])
    assert cov["small_gain_ok"] == (cov["small_gain_product"] < 1.0)
    assert cov["damage"]["inside"] is False  # 20 % is twice the 10 % the design covers
    assert cov["lambda_max"] == 0.0  # damage is not an actuator fault


def test_robustness_section_names_the_verdict(design):
    from cosim.report.validity_figures import robustness_section_html

    lambda_0 = design["adaptive"]["lambda_0"]
    b2 = np.atleast_2d(np.asarray(design["B2"], dtype=float))
    elevator = [FaultSpec(kind="jam", start_s=1.0, surface="elevator")]
    both = elevator + [FaultSpec(kind="jam", start_s=1.0, surface="stabilizer")]
    # losing both surfaces gives lambda_max = 1, outside every D (lambda_0 < 1)
    assert "OUTSIDE D" in robustness_section_html(design, both)
    expected = "inside D" if b2[0, 0] ** 2 < lambda_0 < 1.0 else "OUTSIDE D"
    assert expected in robustness_section_html(design, elevator)
