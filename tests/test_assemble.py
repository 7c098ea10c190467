"""The assembly (cosim/runs/assemble.py): every block of a scenario built and checked once before
anything flies, and the memory estimate counted from the loop's own row layout."""

import itertools
import sys
import textwrap

import pytest

from cosim.config.scenario import load_scenario
from cosim.infra.errors import ScenarioError
from cosim.runs.assemble import assemble
from cosim.runs.runner import fly_in_process
from cosim.sim.loop import _RowLayout, measured_signals, recorded_widths

BASE = """
[scenario]
name = "assembled"
verifies = "the assembly"
duration_s = 2.0

[[reference.fpa]]
time_s = 0.0
fpa_deg = 0.0
"""


def scenario_file(tmp_path, extra=""):
    path = tmp_path / "assembled.toml"
    path.write_text(BASE + textwrap.dedent(extra), encoding="utf-8")
    return path


FAULT = """
[[faults]]
kind = "jam"
surface = "elevator"
start_s = 1.0
"""


@pytest.mark.parametrize(
    "noisy, filtered, adaptive", list(itertools.product((False, True), repeat=3))
)
def test_the_memory_estimate_counts_the_loops_real_row(tmp_path, noisy, filtered, adaptive):
    """recorded_widths (what the estimate reads) is the recorder row _RowLayout lays out and the
    table a flight of the linear plant records, column for column, with and without faults."""
    extra = "[controller]\n" + ("adaptive_rho = true\n" if adaptive else "")
    extra += "input_filter_hz = 5.0\n" if filtered else ""
    extra += "[noise]\nseed = 3\nq_rad_s = 0.001\n" if noisy else ""
    for faulted in (False, True):
        plan = assemble(load_scenario(scenario_file(tmp_path, extra + (FAULT if faulted else ""))))
        sc = plan.scenario
        with plan.airframe() as plant:
            trim = plan.trim(plant)
        controller = plan.build_controller(trim)
        measured = measured_signals(controller)
        widths = recorded_widths(measured, noisy, faulted, filtered, states=5, adaptive=adaptive)
        layout = _RowLayout(1, controller, measured, noisy, faulted, filtered)
        assert widths["recorder"] == len(layout.rec.columns), (faulted, layout.rec.columns)
        linear = plan.linear(trim)
        with linear:
            flight = plan.fly(linear, controller, trim, faults=plan.faults(linear))
        assert flight.stop_time_s == pytest.approx(sc.duration_s)
        assert widths["table"] == len(flight.table.columns), (faulted, list(flight.table.columns))


def test_the_memory_estimate_counts_the_complementary_airspeeds_row(tmp_path):
    """The complementary airspeed is recorded as filt.* like the input filter's output: the
    estimate counts that group, and the flown table has it."""
    plans = {
        name: assemble(load_scenario(scenario_file(tmp_path, extra)))
        for name, extra in (
            ("air data", ""),
            ("complementary", '[controller]\nairspeed = "complementary"\n'),
            ("input filter", "[controller]\ninput_filter_hz = 5.0\n"),
        )
    }
    assert plans["complementary"].run_bytes == plans["input filter"].run_bytes
    assert plans["complementary"].run_bytes > plans["air data"].run_bytes
    plan = plans["complementary"]
    with plan.airframe() as plant:
        trim = plan.trim(plant)
    controller = plan.build_controller(trim)
    widths = recorded_widths(measured_signals(controller), False, False, True, states=5)
    linear = plan.linear(trim)
    with linear:
        flight = plan.fly(linear, controller, trim, faults=plan.faults(linear))
    assert "filt.vtas_mps" in flight.table.columns
    assert widths["table"] == len(flight.table.columns), list(flight.table.columns)


COUNTING_CLASS = '''
CONSTRUCTED = []


class Hold:
    """Holds the trim commands (a deviation controller returning zero)."""

    input_names = ("q_rad_s", "fpa_error_rad")
    diagnostic_names = ()

    def __init__(self, rate_hz):
        self.rate_hz = rate_hz
        CONSTRUCTED.append(rate_hz)

    def new_context(self, inputs0):
        return self

    def step(self, t_s, inputs):
        return [0.0, 0.0, 0.0]
'''


def test_a_users_class_is_loaded_and_constructed_once_for_the_three_flights(tmp_path):
    (tmp_path / "counting_laws.py").write_text(COUNTING_CLASS, encoding="utf-8")
    path = scenario_file(tmp_path, '[controller]\nkind = "python"\nclass = "counting_laws:Hold"\n')
    scenario = load_scenario(path)  # values only: the class is not imported at load
    assert "counting_laws" not in sys.modules
    try:
        # In this process, so the constructions are counted here (a user's class flies in a
        # forked child otherwise: cosim.runs.contained).
        flown = fly_in_process(scenario, progress=False)
        assert flown.outcome.status == "ok"
        assert sys.modules["counting_laws"].CONSTRUCTED == [120]
    finally:
        sys.modules.pop("counting_laws", None)


def test_a_filter_signal_the_controller_does_not_read_is_refused_by_the_assembly(tmp_path):
    path = scenario_file(
        tmp_path, '[controller]\ninput_filter_hz = 5.0\ninput_filter_signals = ["alpha_rad"]\n'
    )
    scenario = load_scenario(path)
    with pytest.raises(ScenarioError) as info:
        assemble(scenario)
    assert info.value.key == "controller.input_filter_signals"
    assert "'alpha_rad' is not a measured signal this controller reads" in info.value.reason
