"""The loop's recorded flight equals a plain recomputation from its own records, on the airframe.

The loop's speed comes from folded matrices, cached nodes and preallocated rows (tests for the
folded controller against the paper's equations are in test_controller.py, for the linear plant's
ZOH step in test_linear_plant.py). What those cannot see is the loop's own bookkeeping on a real
flight: that each recorded command is what the controller returns for the recorded measurement and
reference with the state carried from the previous tick, and that the lock-step prediction is the
paper's model driven by the airframe's recorded positions. Both are recomputed here the plain way,
one tick at a time, from the recorded columns of a stab_runaway flight (51 s, its runaway moved to 2
s so that the fault block acts even if the shipped configuration is stopped by the monitor early;
the recomputation holds over whatever rows were flown).
"""

import math

import numpy as np
import pytest
import scipy.linalg

from cosim.benchmark import bench
from cosim.controllers.ism_uio import IsmUioController
from cosim.runs.assemble import load_design
from cosim.runs.runner import fly_scenario

# Not in `make test-fast` (issue 22): a 60 s flight.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def flown():
    scenario = bench._scenario(bench.QUICK_DURATION_S, {"faults[0].start_s": 2.0})
    assert scenario.timing.plant_rate_hz == scenario.timing.controller_rate_hz  # one frame per tick
    flight = fly_scenario(scenario, progress=False)
    assert flight.outcome.status in ("ok", "diverged")
    assert flight.outcome.time_s > 4.0  # 2 s of runaway at least: its effect is checked below
    design, _, _ = load_design(scenario)
    return scenario, flight, design


def test_recorded_commands_are_the_controller_on_recorded_inputs(flown):
    scenario, flight, design = flown
    table = flight.table
    ctrl = IsmUioController.from_design(
        design,
        flight.trim,
        scenario.timing.controller_rate_hz,
        rho=scenario.controller.rho,
        delta=scenario.controller.delta,
        mode=scenario.controller.mode,
    )
    meas = table[["meas.q_rad_s", "meas.vtas_mps", "meas.theta_rad"]].to_numpy()
    ref = table["ref.fpa_rad"].to_numpy()
    recorded = table[["ctrl.elevator_rad", "ctrl.stabilizer_rad", "ctrl.epr"]].to_numpy()
    x = ctrl.initial_state(meas[0])
    plain = np.empty_like(recorded)
    sigma = np.empty(len(table))
    for j in range(len(table)):
        x_next, out = ctrl.step(j / ctrl.rate_hz, x, meas[j], ref[j])
        plain[j], sigma[j] = out.u, out.sigma[0]
        x = x_next.copy()
    # Same arithmetic in the same order on the same inputs: only the last bit may differ.
    np.testing.assert_allclose(recorded, plain, atol=1e-12, rtol=0)
    np.testing.assert_allclose(table["ctrl.sigma"].to_numpy(), sigma, atol=1e-12, rtol=0)
    # The runaway really moved the stabilizer command away from the controller's (the fault acted).
    cmd = table["cmd.stabilizer_rad"].to_numpy()
    assert np.abs(cmd - recorded[:, 1]).max() > math.radians(1.0)


def test_lockstep_prediction_is_the_linear_model_on_recorded_positions(flown):
    scenario, flight, design = flown
    table, trim = flight.table, flight.trim
    A, B = np.asarray(design["A_p"], float), np.asarray(design["B_p"], float)
    dt = 1.0 / scenario.timing.plant_rate_hz
    aug = np.zeros((7, 7))
    aug[:4, :4], aug[:4, 4:] = A, B
    ed = scipy.linalg.expm(aug * dt)
    Phi, Gam = ed[:4, :4], ed[:4, 4:]
    u0 = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
    pos = table[["plant.elevator_rad", "plant.stabilizer_rad", "plant.epr"]].to_numpy() - u0
    x = np.zeros((len(table), 4))
    for j in range(len(table) - 1):
        # The positions read at the start of a frame drive the model over that frame.
        x[j + 1] = Phi @ x[j] + Gam @ pos[j]
    x0 = np.array([0.0, trim.vtas_mps, trim.alpha_rad, trim.theta_rad])
    plain = x + x0
    recorded = table[
        ["linear.q_rad_s", "linear.vtas_mps", "linear.alpha_rad", "linear.theta_rad"]
    ].to_numpy()
    # A separately computed expm and a different association of the sums: round-off of O(1e-16)
    # relative per step on values of O(100) m/s over 6120 steps stays far below 1e-9.
    np.testing.assert_allclose(recorded, plain, atol=1e-9, rtol=0)
    np.testing.assert_allclose(
        table["linear.fpa_rad"].to_numpy(), plain[:, 3] - plain[:, 2], atol=1e-9, rtol=0
    )
    assert np.ptp(recorded[:, 3]) > math.radians(1.0)  # the model really moved (the climbs)
