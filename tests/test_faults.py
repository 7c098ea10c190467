"""Fault hook logic on a minimal plant built here for that purpose only.

The plant below is a recorder of hook calls with a rate-limited first-order surface model, enough to
check the hooks' own logic (onset, release, command overrides, when a jam sticks). The hooks flying
the real JSBSim airframe are tested with the loop (tests of the runtime loop).
"""

from collections import namedtuple

import numpy as np
import pytest

from cosim.config.scenario import FaultSpec, load_scenario
from cosim.infra.errors import ScenarioError
from cosim.infra.units import RAD_PER_DEG
from cosim.sim.faults import JAM_REACHED_TOL_RAD, FaultHooks

Limits = namedtuple("Limits", "min_rad max_rad rate_limit_rad_s lag_s")
DT = 1.0 / 60.0


class HookPlant:
    """Surfaces that move toward their command at a rate limit; records every fault-hook call."""

    def __init__(self, rate_deg_s=(40.0, 10.0)):
        self.limits = {
            "elevator": Limits(
                -25 * RAD_PER_DEG, 15 * RAD_PER_DEG, rate_deg_s[0] * RAD_PER_DEG, 0.0
            ),
            "stabilizer": Limits(
                -12 * RAD_PER_DEG, 3 * RAD_PER_DEG, rate_deg_s[1] * RAD_PER_DEG, 0.0
            ),
        }
        self.pos = np.array([0.0, -2.0 * RAD_PER_DEG])
        self.stuck = {"elevator": False, "stabilizer": False}
        self.calls = []

    def surface_limits(self, surface):
        return self.limits[surface]

    def set_stuck(self, surface, stuck):
        self.calls.append(("stuck", surface, stuck))
        self.stuck[surface] = stuck

    def set_effectiveness(self, surface, k):
        self.calls.append(("effectiveness", surface, k))

    def set_damage(self, fraction):
        self.calls.append(("damage", fraction))

    def step(self, u, dt):
        for i, s in enumerate(("elevator", "stabilizer")):
            if self.stuck[s]:
                continue
            lim = self.limits[s]
            target = min(max(u[i], lim.min_rad), lim.max_rad)
            step = lim.rate_limit_rad_s * dt
            self.pos[i] += min(max(target - self.pos[i], -step), step)


def fly(faults, plant, duration_s, u_ctrl=None):
    """Run the hooks every controller step; return times, commands sent, positions, active flags."""
    hooks = FaultHooks(faults)
    hooks.validate(plant)
    u_ctrl = np.array([0.0, -2.0 * RAD_PER_DEG, 1.2]) if u_ctrl is None else u_ctrl
    rows = []
    for k in range(round(duration_s / DT) + 1):
        t = k / 60.0
        u, active = hooks.apply(t, u_ctrl, plant.pos, plant)
        rows.append((t, u.copy(), plant.pos.copy(), active))
        plant.step(u, DT)
    t = np.array([r[0] for r in rows])
    return (
        t,
        np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows]),
        np.array([r[3] for r in rows]),
    )


def test_no_faults_passes_the_command_through_unchanged():
    u = np.array([0.01, -0.02, 1.1])
    out, active = FaultHooks(()).apply(0.0, u, np.zeros(2), HookPlant())
    assert out is u and not active


def test_no_override_returns_the_callers_array_and_override_reuses_one_buffer():
    plant = HookPlant()
    hooks = FaultHooks([FaultSpec("runaway", 1.0, "stabilizer", rate_deg_s=1.0, stop="max")])
    hooks.validate(plant)
    u = np.array([0.0, -0.03, 1.0])
    before, _ = hooks.apply(0.5, u, plant.pos, plant)
    assert before is u  # pending: nothing changes, nothing allocated
    a, _ = hooks.apply(1.0, u, plant.pos, plant)
    b, _ = hooks.apply(1.1, u, plant.pos, plant)
    assert a is b and a is not u  # the same internal buffer every step
    assert u[1] == -0.03  # the caller's command is not modified


def test_jam_in_place_sticks_at_onset_and_releases_at_end():
    plant = HookPlant(rate_deg_s=(2.0, 10.0))  # slow, so the elevator is still moving at onset
    t, u, pos, active = fly(
        [FaultSpec("jam", 1.0, "elevator", end_s=2.0)],
        plant,
        3.0,
        u_ctrl=np.array([5 * RAD_PER_DEG, 0.0, 1.0]),
    )
    assert plant.calls == [("stuck", "elevator", True), ("stuck", "elevator", False)]
    assert (
        not active[t < 1.0].any()
        and active[(t >= 1.0) & (t < 2.0)].all()
        and not active[t >= 2.0].any()
    )
    # The controller's command passes through (the jam is in the actuator, not the command).
    assert np.all(u[:, 0] == 5 * RAD_PER_DEG)
    held = pos[(t > 1.0) & (t <= 2.0), 0]
    assert np.all(held == held[0]) and 0.0 < held[0] < 5 * RAD_PER_DEG
    assert pos[-1, 0] > held[0]  # moves again after release


def test_jam_at_a_position_drives_there_then_sticks():
    plant = HookPlant()
    t, u, pos, active = fly([FaultSpec("jam", 1.0, "elevator", position_deg=-3.0)], plant, 3.0)
    target = -3.0 * RAD_PER_DEG
    assert np.all(u[t >= 1.0, 0] == target) and np.all(u[t < 1.0, 0] == 0.0)
    assert plant.calls == [("stuck", "elevator", True)]
    # Stuck only once within the tolerance; from then on it stays put.
    reached = np.argmax(np.abs(pos[:, 0] - target) <= JAM_REACHED_TOL_RAD)
    assert t[reached] > 1.0
    assert np.all(pos[reached:, 0] == pos[reached, 0])
    assert abs(pos[-1, 0] - target) <= JAM_REACHED_TOL_RAD


def test_runaway_ramps_at_its_rate_from_the_onset_position_to_the_stop():
    plant = HookPlant(rate_deg_s=(40.0, 10.0))
    t, u, pos, active = fly(
        [FaultSpec("runaway", 1.0, "stabilizer", rate_deg_s=2.0, stop="max")], plant, 5.0
    )
    cmd_deg = u[:, 1] / RAD_PER_DEG
    # From -2 deg at onset, 2 deg/s: +3 deg (the stop) is reached 2.5 s later and held.
    ramp = (t >= 1.0) & (t <= 3.5)
    np.testing.assert_allclose(
        cmd_deg[ramp], -2.0 + 2.0 * (t[ramp] - 1.0), atol=1e-9
    )  # exact arithmetic
    assert np.all(cmd_deg[t >= 3.5] == pytest.approx(3.0, abs=1e-12))
    assert cmd_deg.max() <= 3.0 + 1e-12
    assert np.all(u[:, 0] == 0.0) and np.all(u[:, 2] == 1.2)  # other channels untouched
    assert pos[-1, 1] == pytest.approx(3 * RAD_PER_DEG, abs=1e-12)


def test_runaway_to_a_target_below_and_faster_than_the_actuator():
    plant = HookPlant(rate_deg_s=(40.0, 1.0))
    t, u, pos, _ = fly(
        [FaultSpec("runaway", 0.0, "stabilizer", rate_deg_s=5.0, target_deg=-6.0)], plant, 6.0
    )
    assert np.all(np.diff(u[:, 1]) <= 0.0)  # runs downward, monotonic
    assert u[-1, 1] == pytest.approx(-6 * RAD_PER_DEG)
    # The actuator's own 1 deg/s still limits the surface: 4 deg of travel takes 4 s.
    rate = np.abs(np.diff(pos[:, 1])) / DT
    assert rate.max() <= 1.0 * RAD_PER_DEG * (1 + 1e-9)
    assert pos[-1, 1] == pytest.approx(-6 * RAD_PER_DEG, abs=1e-9)


def test_hardover_commands_the_stop_at_once_and_end_gives_the_command_back():
    plant = HookPlant()
    t, u, pos, active = fly(
        [FaultSpec("hardover", 1.0, "elevator", end_s=2.0, stop="min")], plant, 3.0
    )
    assert np.all(u[(t >= 1.0) & (t < 2.0), 0] == -25 * RAD_PER_DEG)
    assert np.all(u[t >= 2.0, 0] == 0.0)
    # Full actuator rate (40 deg/s) while hard over.
    rate = np.diff(pos[:, 0]) / DT
    assert rate.min() == pytest.approx(-40 * RAD_PER_DEG)


def test_loss_of_effectiveness_and_damage_go_through_the_plant_hooks_not_the_command():
    plant = HookPlant()
    t, u, _, active = fly(
        [
            FaultSpec("loss_of_effectiveness", 1.0, "stabilizer", end_s=2.0, effectiveness=0.4),
            FaultSpec("airframe_damage", 1.5, damage_fraction=0.1, index=1),
        ],
        plant,
        3.0,
    )
    assert plant.calls == [
        ("effectiveness", "stabilizer", 0.4),
        ("damage", 0.1),
        ("effectiveness", "stabilizer", 1.0),
    ]
    assert np.all(u[:, 1] == -2.0 * RAD_PER_DEG)  # commands untouched
    assert active[t >= 1.0].all()


def test_onset_is_the_first_step_at_or_after_start():
    plant = HookPlant()
    hooks = FaultHooks([FaultSpec("airframe_damage", 0.1, damage_fraction=0.1)])
    hooks.validate(plant)
    u = np.zeros(3)
    # 0.1 is not a multiple of 1/60 s: 6/60 = 0.1 exactly in decimal, but as floats k/60 may round
    # low.
    assert not hooks.apply(5 / 60, u, plant.pos, plant)[1]
    assert hooks.apply(6 / 60, u, plant.pos, plant)[1]
    assert plant.calls == [("damage", 0.1)]


def test_validate_refuses_what_the_plant_cannot_apply():
    plant = HookPlant()
    with pytest.raises(
        ScenarioError,
        match=r"x.toml: faults\[0\].target_deg: 5 deg is outside the stabilizer's limits",
    ):
        FaultHooks(
            [FaultSpec("runaway", 1.0, "stabilizer", rate_deg_s=1.0, target_deg=5.0)],
            source="x.toml",
        ).validate(plant)
    with pytest.raises(ScenarioError, match=r"faults\[2\].position_deg: -30 deg is outside"):
        FaultHooks([FaultSpec("jam", 1.0, "elevator", position_deg=-30.0, index=2)]).validate(plant)

    class NoDamage(HookPlant):
        set_damage = None

    with pytest.raises(ScenarioError, match="cannot apply a 'airframe_damage' fault"):
        FaultHooks([FaultSpec("airframe_damage", 1.0, damage_fraction=0.1)]).validate(NoDamage())

    class OneSurface(HookPlant):
        def surface_limits(self, surface):
            if surface != "elevator":
                raise KeyError(surface)
            return self.limits[surface]

    with pytest.raises(
        ScenarioError, match=r"faults\[0\].surface: the plant has no surface 'stabilizer'"
    ):
        FaultHooks([FaultSpec("hardover", 1.0, "stabilizer", stop="max")]).validate(OneSurface())


def test_hooks_take_a_scenario_and_name_its_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        '[scenario]\nname = "s"\nverifies = "v"\nduration_s = 10.0\n'
        '[[faults]]\nsurface = "stabilizer"\nkind = "runaway"\nstart_s = 1.0\nrate_deg_s = '
        "1.0\ntarget_deg = 4.0\n"
    )
    scenario = load_scenario(path)
    for hooks in (FaultHooks(scenario), FaultHooks(scenario.faults)):  # the specs know their file
        assert len(hooks) == 1
        with pytest.raises(ScenarioError) as info:
            hooks.validate(HookPlant())
        assert str(info.value).startswith(f"{path}: faults[0].target_deg: ")


# Fault sets covering every kind, overlapping, with and without release, for the short-path tests.
_MIXED = [
    [FaultSpec("runaway", 0.5, "stabilizer", rate_deg_s=2.0, stop="max", end_s=4.0)],
    [FaultSpec("runaway", 0.0, "stabilizer", rate_deg_s=5.0, target_deg=-6.0)],
    [
        FaultSpec("jam", 1.0, "elevator", position_deg=-3.0, end_s=3.0),
        FaultSpec(
            "loss_of_effectiveness", 0.7, "stabilizer", effectiveness=0.5, end_s=2.5, index=1
        ),
    ],
    [
        FaultSpec("jam", 1.0, "elevator", end_s=2.0),
        FaultSpec("hardover", 2.5, "stabilizer", stop="min", index=1),
        FaultSpec("airframe_damage", 1.5, damage_fraction=0.1, end_s=3.5, index=2),
    ],
]


def _run(specs, full_pass, use_out):
    """Commands, flags and hook calls of the hooks over 5 s, the short path allowed or not."""
    plant = HookPlant(rate_deg_s=(20.0, 3.0))
    hooks = FaultHooks(specs)
    hooks.validate(plant)
    out = np.empty(3)
    rows = []
    for k in range(301):
        t = k / 60.0
        u_ctrl = np.array([0.01 * np.sin(0.1 * k), -0.035 + 0.002 * np.cos(0.07 * k), 1.2])
        if full_pass:
            hooks._quiet_until_s = -np.inf  # every step through the full pass over the faults
        u, active = (
            hooks.apply(t, u_ctrl, plant.pos, plant, out)
            if use_out
            else hooks.apply(t, u_ctrl, plant.pos, plant)
        )
        assert (u is out) if use_out else (u is u_ctrl or u is hooks._u)
        rows.append((u.copy(), bool(active)))
        plant.step(u, DT)
    return np.array([r[0] for r in rows]), [r[1] for r in rows], plant.calls


@pytest.mark.parametrize("specs", _MIXED)
def test_short_path_and_out_give_the_full_pass_to_the_last_bit(specs):
    """Between onsets and releases apply() takes a short path (and keeps a command that no longer
    changes); with ``out`` it writes into the caller's array. Neither changes a number."""
    ref_u, ref_active, ref_calls = _run(specs, full_pass=True, use_out=False)
    assert any(ref_active)
    for use_out in (False, True):
        u, active, calls = _run(specs, full_pass=False, use_out=use_out)
        assert u.tobytes() == ref_u.tobytes()
        assert active == ref_active and calls == ref_calls


def test_runaway_command_is_the_ramp_formula_exactly():
    plant = HookPlant()
    t, u, pos, _ = fly(
        [FaultSpec("runaway", 1.0, "stabilizer", rate_deg_s=2.0, stop="max")], plant, 5.0
    )
    start, rate, stop = -2.0 * RAD_PER_DEG, 2.0 * RAD_PER_DEG, 3.0 * RAD_PER_DEG
    on = t >= 1.0
    expected = [min(start + rate * (ti - 1.0), stop) for ti in t[on]]
    assert u[on, 1].tolist() == expected
