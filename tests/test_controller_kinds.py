"""Controller kinds other than the paper's law: state-space systems (inline, files, functions) and
Python classes, parsed, refused when they cannot fly, and flown on the real JSBSim airframe."""

import math
import textwrap
from types import SimpleNamespace

import control
import numpy as np
import pytest

from cosim.config.scenario import load_scenario
from cosim.controllers.kinds import build_controller
from cosim.controllers.protocol import COMMAND_NAMES, SIGNAL_NAMES, Controller
from cosim.controllers.statespace import StateSpaceController
from cosim.infra.errors import ScenarioError
from cosim.infra.outcomes import RunStatus
from cosim.plants.actuators import TrimPoint
from cosim.runs.runner import fly_scenario, run_scenario

# Not in `make test-fast` (issue 22): flights of every controller kind, FMUs among them.
pytestmark = pytest.mark.slow

TRIM = TrimPoint(
    mass_kg=263000.0,
    vtas_mps=92.6,
    altitude_m=600.0,
    alpha_rad=0.1,
    theta_rad=0.1,
    fpa_rad=0.0,
    elevator_rad=-0.02,
    stabilizer_rad=-0.03,
    epr=1.2,
    thrust_fraction=0.25,
)

BASE = """
[scenario]
name = "k"
verifies = "a controller kind"
duration_s = {duration}

[[reference.fpa]]
time_s = 0.0
fpa_deg = 0.0
"""


def scenario_file(tmp_path, controller_toml, duration=3.0, extra=""):
    path = tmp_path / "k.toml"
    path.write_text(BASE.format(duration=duration) + textwrap.dedent(controller_toml) + extra)
    return path


def refused(path, key, reason_part):
    """Refused at load, or by the assembly (a class is loaded once, before anything flies)."""
    from cosim.runs.assemble import assemble

    with pytest.raises(ScenarioError) as info:
        assemble(load_scenario(path))
    assert info.value.key == key, str(info.value)
    assert reason_part in info.value.reason, str(info.value)


def test_the_signal_and_command_names_are_defined_once():
    """The tables, the controller contract and the plants take them from cosim.config.names."""
    from cosim.config import controller_models, names
    from cosim.plants import interface

    assert controller_models.SIGNAL_NAMES is SIGNAL_NAMES is names.SIGNAL_NAMES
    assert controller_models.COMMAND_NAMES is COMMAND_NAMES is interface.COMMAND_NAMES
    assert names.MEASURED_SIGNALS == SIGNAL_NAMES[:6]


# ----------------------------------------------------------------------------------------------
# statespace: the sampled system


def test_a_continuous_system_is_sampled_exactly_by_zoh_with_trim_and_order_folded_in():
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    B = np.array([[0.0, 0.1], [1.0, 0.0]])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    D = np.array([[0.0, 0.2], [0.1, 0.0], [0.0, 0.0]])
    rate = 50
    outputs = ["epr_cmd", "elevator_cmd_rad", "stabilizer_cmd_rad"]  # rows of C, D in this order
    inputs = ["vtas_mps", "fpa_error_rad"]
    ctrl = StateSpaceController.from_matrices(
        A,
        B,
        C,
        D,
        dt_s=None,
        rate_hz=rate,
        input_names=inputs,
        output_names=outputs,
        trim=TRIM,
        signals="deviation",
    )
    assert isinstance(ctrl, Controller)
    sysd = control.c2d(control.ss(A, B, C, D), 1.0 / rate, method="zoh")
    rng = np.random.default_rng(3)
    u_dev = rng.normal(size=(40, 2)) * [1.0, 0.01]
    ctx = ctrl.new_context([TRIM.vtas_mps, 0.0])
    x = np.zeros(2)
    u_trim = {
        "elevator_cmd_rad": TRIM.elevator_rad,
        "stabilizer_cmd_rad": TRIM.stabilizer_rad,
        "epr_cmd": TRIM.epr,
    }
    for k, du in enumerate(u_dev):
        got = ctx.step(k / rate, [TRIM.vtas_mps + du[0], du[1]])
        y = sysd.C @ x + sysd.D @ du
        want = [y[outputs.index(name)] + u_trim[name] for name in COMMAND_NAMES]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        x = sysd.A @ x + sysd.B @ du
    # Absolute signals: no offsets at all; the elevator is D's second row (outputs' order).
    absolute = StateSpaceController.from_matrices(
        A,
        B,
        C,
        D,
        dt_s=None,
        rate_hz=rate,
        input_names=inputs,
        output_names=outputs,
        signals="absolute",
    )
    np.testing.assert_allclose(
        absolute.new_context([0, 0]).step(0.0, [1.0, 0.0]), [0.1, 0.0, 0.0], rtol=0, atol=1e-15
    )


def _lqr_like_files(tmp_path):
    """The same discrete system as inline matrices, a TOML file, an npz file and a function."""
    A, B = [[0.9, 0.0], [0.1, 0.95]], [[0.01, 0.0], [0.0, 0.02]]
    C, D = [[1.0, 0.0], [0.0, 1.0], [0.3, 0.2]], [[0.0, 0.0], [0.0, 0.0], [0.1, 0.0]]
    dt = 1.0 / 60
    (tmp_path / "sys.toml").write_text(
        f'time = "discrete"\ndt_s = {dt!r}\ninputs = ["fpa_error_rad", "vtas_error_mps"]\n'
        f'outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\nA = {A}\nB = {B}\nC = '
        f"{C}\nD = {D}\n"
    )
    np.savez(tmp_path / "sys.npz", A=A, B=B, C=C, D=D, dt_s=dt)
    (tmp_path / "my_systems.py").write_text(
        textwrap.dedent(f"""
        import control
        def discrete():
            return control.ss({A}, {B}, {C}, {D}, {dt!r})
        def not_a_system():
            return 42
        def nonlinear():
            # x[k+1] = 0.5 x[k] + u0 ; y = [x, 0, u1**2]
            return control.nlsys(lambda t, x, u, p: 0.5 * x + u[0],
                                 lambda t, x, u, p: [x[0], 0.0, u[1] ** 2],
                                 states=1, inputs=2, outputs=3, dt={dt!r})
        def nonlinear_continuous():
            # x' = -x + u0 ; y = [x, 0, 0]: held u0 gives x(t + dt) = e^-dt x + (1 - e^-dt) u0
            return control.nlsys(lambda t, x, u, p: -x + u[0], lambda t, x, u, p: [x[0], 0.0, 0.0],
                                 states=1, inputs=2, outputs=3)
    """)
    )
    return A, B, C, D, dt


def test_a_system_from_inline_matrices_a_file_or_a_function_is_the_same_controller(tmp_path):
    A, B, C, D, dt = _lqr_like_files(tmp_path)
    io = (
        'inputs = ["fpa_error_rad", "vtas_error_mps"]\noutputs = ["elevator_cmd_rad", '
        '"stabilizer_cmd_rad", "epr_cmd"]\n'
    )
    variants = {
        "inline": f'[controller]\nkind = "statespace"\ntime = "discrete"\n{io}A = {A}\nB = {B}\nC '
        f"= {C}\nD = {D}\n",
        "toml": '[controller]\nkind = "statespace"\nsystem = "sys.toml"\n',
        "npz": f'[controller]\nkind = "statespace"\nsystem = "sys.npz"\n{io}',
        "function": f'[controller]\nkind = "statespace"\nsystem = "my_systems:discrete"\n{io}',
    }
    built = {}
    for name, text in variants.items():
        spec = load_scenario(
            scenario_file(tmp_path, text, extra="\n[timing]\ncontroller_rate_hz = 60\n")
        ).controller
        assert spec.kind == "statespace" and spec.dt_s == pytest.approx(dt)
        built[name] = build_controller(spec, None, TRIM, 60)
    for name, ctrl in built.items():
        np.testing.assert_array_equal(ctrl.M, built["inline"].M, err_msg=name)


def test_a_nonlinear_iosystem_steps_its_own_update_and_output(tmp_path):
    _lqr_like_files(tmp_path)
    io = (
        'inputs = ["fpa_error_rad", "vtas_error_mps"]\noutputs = ["elevator_cmd_rad", '
        '"stabilizer_cmd_rad", "epr_cmd"]\n'
    )
    text = (
        '[controller]\nkind = "statespace"\nsignals = "absolute"\nsystem = '
        f'"my_systems:nonlinear"\n{io}'
    )
    spec = load_scenario(
        scenario_file(tmp_path, text, extra="\n[timing]\ncontroller_rate_hz = 60\n")
    ).controller
    ctx = build_controller(spec, None, TRIM, 60).new_context([0.0, 0.0])
    x, outs = 0.0, []
    for k, u in enumerate([(1.0, 2.0), (0.0, -1.0), (2.0, 0.5)]):
        outs.append(ctx.step(k / 60, list(u)))
        assert outs[-1] == [x, 0.0, u[1] ** 2]
        x = 0.5 * x + u[0]


def test_a_continuous_nonlinear_iosystem_is_integrated_over_each_period_with_its_inputs_held(
    tmp_path,
):
    _lqr_like_files(tmp_path)
    io = (
        'inputs = ["fpa_error_rad", "vtas_error_mps"]\noutputs = ["elevator_cmd_rad", '
        '"stabilizer_cmd_rad", "epr_cmd"]\n'
    )
    text = (
        '[controller]\nkind = "statespace"\nsignals = "absolute"\nsystem = '
        f'"my_systems:nonlinear_continuous"\n{io}'
    )
    spec = load_scenario(
        scenario_file(tmp_path, text, extra="\n[timing]\ncontroller_rate_hz = 60\n")
    ).controller
    assert spec.dt_s is None
    ctx = build_controller(spec, None, TRIM, 60).new_context([0.0, 0.0])
    decay, x = math.exp(-1.0 / 60), 0.0
    for k, u0 in enumerate([1.0, 1.0, -2.0, 0.5]):
        out = ctx.step(k / 60, [u0, 0.0])
        assert out[0] == pytest.approx(x, abs=1e-8)
        x = decay * x + (1.0 - decay) * u0


@pytest.mark.parametrize(
    "text, key, reason",
    [
        (
            'kind = "statespace"\ninputs = ["q_rad_s"]\noutputs = ["elevator_cmd_rad", '
            '"stabilizer_cmd_rad", "epr_cmd"]\n'
            "D = [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]\n",
            "controller.D",
            "must be 3x1",
        ),
        (
            'kind = "statespace"\ninputs = ["q_rad_s"]\noutputs = ["elevator_cmd_rad", '
            '"epr_cmd"]\nD = [[1.0], [0.0]]\n',
            "controller.outputs",
            "must name each command once",
        ),
        (
            'kind = "statespace"\ninputs = ["beta_rad"]\noutputs = ["elevator_cmd_rad", '
            '"stabilizer_cmd_rad", "epr_cmd"]\n'
            "D = [[1.0], [0.0], [0.0]]\n",
            "controller.inputs[0]",
            "must be one of",
        ),
        (
            'kind = "statespace"\ntime = "discrete"\ndt_s = 0.1\ninputs = ["q_rad_s"]\n'
            'outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\nA = [[0.5]]\nB = '
            "[[1.0]]\n"
            "C = [[1.0], [0.0], [0.0]]\nD = [[0.0], [0.0], [0.0]]\n",
            "controller.dt_s",
            "must equal the controller period",
        ),
        (
            'kind = "statespace"\ninputs = ["q_rad_s"]\noutputs = ["elevator_cmd_rad", '
            '"stabilizer_cmd_rad", "epr_cmd"]\n'
            "A = [[0.5]]\nD = [[0.0], [0.0], [0.0]]\n",
            "controller.B",
            "needs A, B and C",
        ),
        (
            'kind = "statespace"\nsystem = "absent.toml"\n',
            "controller.system",
            "no such system file",
        ),
        (
            'kind = "statespace"\nsystem = "my_systems:not_a_system"\ninputs = ["q_rad_s"]\n'
            'outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\n',
            "controller.system",
            "returned int",
        ),
        (
            'kind = "statespace"\nsystem = "no_such_module:f"\ninputs = ["q_rad_s"]\n'
            'outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\n',
            "controller.system",
            "cannot import",
        ),
        (
            'kind = "statespace"\nsystem = "sys.toml"\ninputs = ["q_rad_s", "fpa_error_rad"]\n',
            "controller.inputs",
            "differs from the system's own",
        ),
        (
            'kind = "statespace"\nsystem = "sys.toml"\ntime = "continuous"\n',
            "controller.time",
            "but sys.toml is discrete",
        ),
        ('kind = "pid"\n', "controller.kind", "must be one of"),
        ('kind = "python"\nclass = "my_laws:Absent"\n', "controller.class", "has no 'Absent'"),
        (
            'kind = "python"\nclass = "my_laws:NotAController"\n',
            "controller.class",
            "does not implement",
        ),
        (
            'kind = "python"\nclass = "my_laws:Recorder"\n[controller.options]\nbad = 1\n',
            "controller.options",
            "unexpected keyword",
        ),
        (
            'kind = "python"\nclass = "my_laws:Recorder"\nsignals = "relative"\n',
            "controller.signals",
            "must be one of",
        ),
        ('gains = "paper"\nsignals = "absolute"\n', "controller.signals", "unknown key"),
        (
            'kind = "ism_uio"\nallocation_weights = [1.0, 0.0]\n',
            "controller.allocation_weights[1]",
            "must be in",
        ),
        (
            "allocation_weights = [1.0, 0.1]\n",
            "controller.allocation_weights",
            'needs gains = "synthesized"',
        ),
        (
            'gains = "synthesized"\nallocation_weights = [1.0]\n',
            "controller.allocation_weights",
            "at least 2",
        ),
    ],
)
def test_a_controller_that_cannot_fly_is_refused_naming_the_key(tmp_path, text, key, reason):
    _lqr_like_files(tmp_path)
    _user_laws(tmp_path)
    refused(
        scenario_file(
            tmp_path, "[controller]\n" + text, extra="\n[timing]\ncontroller_rate_hz = 60\n"
        ),
        key,
        reason,
    )


# ----------------------------------------------------------------------------------------------
# flights on the airframe


def _user_laws(tmp_path):
    (tmp_path / "my_laws.py").write_text(
        textwrap.dedent("""
        class Recorder:
            '''Holds the trim (zero deviation), reporting the inputs it was given as diagnostics.'''
            diagnostic_names = ("seen_vtas", "seen_alpha", "seen_fpa_error")

            def __init__(self, rate_hz, fail_at_s=None, short=False):
                self.rate_hz, self.fail_at_s, self.short = rate_hz, fail_at_s, short
                self.input_names = ("vtas_mps", "alpha_rad", "fpa_error_rad")

            def new_context(self, inputs0):
                return Flight(self, inputs0)

        class Flight:
            closed = []

            def __init__(self, law, inputs0):
                self.law, self.first = law, list(inputs0)

            def step(self, t_s, inputs):
                if self.law.fail_at_s is not None and t_s >= self.law.fail_at_s:
                    raise RuntimeError("sensor voting lost")
                if self.law.short:
                    return [0.0, 0.0]
                return [0.0, 0.0, 0.0, *inputs]

            def close(self):
                Flight.closed.append(self.first)

        class NotAController:
            def __init__(self, rate_hz):
                self.rate_hz = rate_hz
    """)
    )


def test_a_statespace_controller_flies_the_airframe_without_the_papers_sections(tmp_path):
    """A zero controller (deviation convention) holds the trim commands exactly; the run has no
    switching function or observer columns, and the report and metrics cope."""
    text = (
        '[controller]\nkind = "statespace"\ninputs = ["fpa_error_rad"]\n'
        'outputs = ["elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd"]\nD = [[0.0], [0.0], '
        "[0.0]]\n"
    )
    import json

    import pandas as pd

    result = run_scenario(
        load_scenario(scenario_file(tmp_path, text)), out_dir=tmp_path / "run", progress=False
    )
    assert result.status is RunStatus.OK and result.metrics["passed"]
    table = pd.read_parquet(tmp_path / "run" / "timeseries.parquet")
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    trim = SimpleNamespace(**manifest["trim"])
    html = (tmp_path / "run" / "report.html").read_text()
    assert "<h2>States and tracking error</h2>" in html
    for absent in ("switching function</h2>", "<h2>Observer error</h2>", "Design robustness"):
        assert absent not in html
    assert result.metrics["max_abs_sigma"] is None
    np.testing.assert_array_equal(table["ctrl.elevator_rad"], trim.elevator_rad)
    np.testing.assert_array_equal(table["ctrl.stabilizer_rad"], trim.stabilizer_rad)
    np.testing.assert_array_equal(table["ctrl.epr"], trim.epr)
    assert not [c for c in table.columns if c.startswith(("ctrl.sigma", "obs.", "ctrl.x_r"))]
    assert manifest["controller"]["kind"] == "statespace" and manifest["controller"]["inputs"] == [
        "fpa_error_rad"
    ]
    # From trim with trim commands the airframe stays near trim for 3 s.
    assert np.abs(np.degrees(table["plant.fpa_rad"] - trim.fpa_rad)).max() < 0.2


@pytest.mark.parametrize("signals", ["deviation", "absolute"])
def test_a_python_class_sees_its_signals_in_its_convention(tmp_path, signals):
    _user_laws(tmp_path)
    noise = "\n[noise]\nseed = 5\nalpha_rad = 0.001\n"
    path = scenario_file(
        tmp_path,
        f'[controller]\nkind = "python"\nclass = "my_laws:Recorder"\nsignals = "{signals}"\n',
        extra=noise,
    )
    flown = fly_scenario(load_scenario(path), progress=False)
    t, trim = flown.table, flown.trim
    assert flown.outcome.status is RunStatus.OK
    vtas_offset = trim.vtas_mps if signals == "deviation" else 0.0
    alpha_offset = trim.alpha_rad if signals == "deviation" else 0.0
    np.testing.assert_allclose(
        t["ctrl.seen_vtas"], t["plant.vtas_mps"] - vtas_offset, rtol=0, atol=1e-9
    )
    # alpha is read through its noise (recorded as meas.alpha_rad), vtas without (aliased to plant).
    np.testing.assert_allclose(
        t["ctrl.seen_alpha"], t["meas.alpha_rad"] - alpha_offset, rtol=0, atol=1e-12
    )
    assert 0.0005 < np.std(t["meas.alpha_rad"] - t["plant.alpha_rad"]) < 0.002
    np.testing.assert_allclose(
        t["ctrl.seen_fpa_error"], t["ref.fpa_rad"] - t["plant.fpa_rad"], rtol=0, atol=1e-12
    )
    # Zero deviation is the trim; zero absolute is the surfaces at 0 and EPR 0 (commands as given).
    want = trim.elevator_rad if signals == "deviation" else 0.0
    np.testing.assert_array_equal(t["ctrl.elevator_rad"], want)


def test_a_python_class_failing_mid_flight_fails_the_run_and_keeps_the_data(tmp_path):
    _user_laws(tmp_path)
    path = scenario_file(
        tmp_path,
        '[controller]\nkind = "python"\nclass = "my_laws:Recorder"\n'
        "[controller.options]\nfail_at_s = 1.5\n",
    )
    flown = fly_scenario(load_scenario(path), progress=False)
    assert flown.outcome.status is RunStatus.FAILED
    assert "my_laws:Recorder step raised RuntimeError: sensor voting lost" in flown.outcome.reason
    assert "t = 1.500 s" in flown.outcome.reason
    assert math.isclose(flown.table["time_s"].iloc[-1], 1.5 - 1.0 / 120)  # rows up to the failure


def test_a_step_returning_too_few_values_fails_the_run_with_the_counts(tmp_path):
    _user_laws(tmp_path)
    path = scenario_file(
        tmp_path,
        '[controller]\nkind = "python"\nclass = "my_laws:Recorder"\n'
        "[controller.options]\nshort = true\n",
    )
    flown = fly_scenario(load_scenario(path), progress=False)
    assert flown.outcome.status is RunStatus.FAILED
    assert "returned 2 values, not 6 (3 commands and 3 diagnostics)" in flown.outcome.reason


def test_cosim_run_refuses_a_bad_controller_in_one_line_and_writes_nothing(tmp_path, capsys):
    from cosim.cli import main as cli_main

    _user_laws(tmp_path)
    path = scenario_file(
        tmp_path, '[controller]\nkind = "python"\nclass = "my_laws:NotAController"\n'
    )
    out = tmp_path / "run"
    assert cli_main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and "controller.class" in err[0]
        and "does not implement the Controller protocol" in err[0]
    )
    assert not out.exists()


def test_weighted_allocation_flies_the_design_rebuilt_for_the_weighted_model(tmp_path):
    """allocation_weights rebuild the synthesized design on B W^1/2 (the artifact says so) and the
    runtime law flies it; W = I is the unweighted design."""
    step = "\n[[reference.fpa]]\ntime_s = 0.5\nfpa_deg = 2.0\n"
    text = '[controller]\ngains = "synthesized"\nallocation_weights = [1.0, 0.1]\n'
    scenario = load_scenario(scenario_file(tmp_path, text, extra=step))
    assert scenario.allocation_weights == (1.0, 0.1)
    flown = fly_scenario(scenario, progress=False)
    assert flown.design["allocation_weights"] == [1.0, 0.1]
    assert "allocation_weights=[1.0, 0.1]" in flown.design_source
    unweighted = fly_scenario(
        load_scenario(scenario_file(tmp_path, '[controller]\ngains = "synthesized"\n', extra=step)),
        progress=False,
    )
    assert "allocation_weights" not in unweighted.design
    assert flown.outcome.status is RunStatus.OK
    # Less weight on the stabilizer: it moves less than in the unweighted flight for the same steps.
    moved = {
        name: np.ptp(f.table["ctrl.stabilizer_rad"])
        for name, f in (("w", flown), ("i", unweighted))
    }
    print(
        f"stabilizer command range: W = diag(1, 0.1) {np.degrees(moved['w']):.3f} deg, "
        f"W = I {np.degrees(moved['i']):.3f} deg"
    )
    assert moved["w"] < 0.8 * moved["i"] and moved["i"] > math.radians(0.1)
