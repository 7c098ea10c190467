"""The FMU controller kind: FMI 2.0 and 3.0 co-simulation FMUs checked, stepped and freed.

Every FMU flown here is built inside the test session (tests/fmu_builders.py: pythonfmu for FMI 2.0,
pythonfmu3 for FMI 3.0 with array variables and a structural parameter, gcc for a C FMI 3.0 FMU with
Float32 variables) and loaded by FMPy through the FMI binaries those packages ship or gcc made. The
FMUs' Python slaves run in this interpreter, so their module-level ``EVENTS`` lists show what the
FMI calls did.
"""

import gc
import math
import os
import sys
import zipfile

import fmu_builders as builders
import numpy as np
import pytest

from cosim.controllers.fmu import FmuController
from cosim.controllers.fmu_check import FmuPlan, check_fmu_controller
from cosim.infra.errors import ControllerFailure, ScenarioError

# Not in `make test-fast` (issue 22): builds a dozen FMUs and flies them.
pytestmark = pytest.mark.slow

SOURCE = "scenarios/fmu_case.toml"
COMMANDS = ("elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd")
GAIN_OUT = dict(zip(COMMANDS, ("y_gain", "y_sum", "y_time")))
GAIN_IN = {"u_a": "q_rad_s", "u_b": "fpa_error_rad"}
SPACE_OUT = dict(zip(COMMANDS, ("y[0]", "Y2[1][0]", "z")))
SPACE_IN = {"u": ["q_rad_s", "theta_rad", "vtas_mps"], "w": "fpa_error_rad"}


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """Every FMU and non-FMU file the tests use, built once per session."""
    root = tmp_path_factory.mktemp("fmus")
    f = {
        "gain2": builders.build_gain2(root / "gain2"),
        "space3": builders.build_space3(root / "space3"),
        "me3": builders.build_me3(root / "me3"),
        "fixed2": builders.build_gain2(
            root / "fixed2", module="cosim_gain2_fixed", fixed_step_s=0.01
        ),
        "c32": builders.build_c_lag32(root / "c32"),
    }
    f["win2"] = builders.without_platform(f["gain2"], root / "WinOnly2.fmu", "linux64")
    f["win3"] = builders.without_platform(f["space3"], root / "WinOnly3.fmu", "x86_64-linux")
    f["fmi1"] = builders.fmi1_fmu(root / "Old1.fmu")
    (root / "notes.fmu").write_text("a text file, not an archive\n")
    f["text"] = root / "notes.fmu"
    (root / "garbage.fmu").write_bytes(bytes((i * 97 + 13) % 256 for i in range(4096)))
    f["garbage"] = root / "garbage.fmu"
    f["truncated"] = root / "truncated.fmu"
    f["truncated"].write_bytes(f["gain2"].read_bytes()[:2000])
    f["dir"] = root / "extracted.fmu"
    f["dir"].mkdir()
    f["missing"] = root / "nowhere.fmu"
    f["fifo"] = root / "pipe.fmu"
    os.mkfifo(f["fifo"])
    with zipfile.ZipFile(root / "NoDescription.fmu", "w") as z:
        z.writestr("binaries/linux64/x.so", b"\x7fELF")
    f["nodesc"] = root / "NoDescription.fmu"
    with zipfile.ZipFile(root / "BadXml.fmu", "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'><unclosed>")
    f["badxml"] = root / "BadXml.fmu"
    with zipfile.ZipFile(
        root / "Invalid.fmu", "w"
    ) as z:  # well-formed XML the FMI 2.0 schema rejects
        z.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0' modelName='m'/>")
    f["invalid"] = root / "Invalid.fmu"
    # A stored (uncompressed) description with one byte flipped: the archive opens, its CRC fails.
    with zipfile.ZipFile(f["gain2"]) as z:
        text = z.read("modelDescription.xml")
    with zipfile.ZipFile(root / "Damaged.fmu", "w", zipfile.ZIP_STORED) as z:
        z.writestr("modelDescription.xml", text)
    damaged = bytearray((root / "Damaged.fmu").read_bytes())
    at = damaged.index(b"fmiModelDescription")
    damaged[at] ^= 0x20
    (root / "Damaged.fmu").write_bytes(bytes(damaged))
    f["damaged"] = root / "Damaged.fmu"
    return f


def gain_plan(fmus, parameters=None, rate_hz=100, inputs=GAIN_IN, outputs=GAIN_OUT, fmu="gain2"):
    return check_fmu_controller(SOURCE, fmus[fmu], inputs, outputs, parameters or {}, rate_hz)


def fly(controller, inputs, steps):
    """``steps`` ticks at the controller rate from t = 0 with inputs(t); the commands, rows."""
    context = controller.new_context(inputs(0.0))
    try:
        return np.array(
            [
                context.step(k / controller.rate_hz, inputs(k / controller.rate_hz))
                for k in range(steps)
            ]
        )
    finally:
        context.close()


def events(module):
    return builders.slave_module(module).EVENTS


# ----------------------------------------------------------------------------------------------
# Flying


def test_the_fmi2_gain_fmu_flies_the_numbers_its_law_gives(fmus):
    parameters = {"k": 3.0, "offset": 0.5, "count": 4, "enabled": False}
    plan = gain_plan(fmus, parameters)
    assert isinstance(plan, FmuPlan) and plan.fmi_version == "2.0"
    controller = FmuController(fmus["gain2"], plan, 100, parameters)
    assert controller.input_names == ("q_rad_s", "fpa_error_rad")
    assert controller.diagnostic_names == () and controller.rate_hz == 100

    def inputs(t):
        return [math.sin(3.0 * t), 1.0 + 2.0 * t]

    mark = len(events("cosim_gain2"))
    u = fly(controller, inputs, 200)
    t = np.arange(200) / 100
    # The slave evaluates the same double expressions in the same order: equal to the last bit.
    np.testing.assert_array_equal(u[:, 0], 3.0 * np.sin(3.0 * t) + 0.5)
    # y_sum is the Euler integral x += u_b dt done in the step from t: after it, x(t + dt) includes
    # u_b(t).
    expected_sum = np.zeros(200)
    x = 0.0
    for k in range(200):
        x += (1.0 + 2.0 * t[k]) * 0.01
        expected_sum[k] = x
    np.testing.assert_array_equal(u[:, 1], expected_sum)
    # The step from t is asked at the loop's communication point t itself.
    np.testing.assert_array_equal(u[:, 2], t)
    init = [e for e in events("cosim_gain2")[mark:] if isinstance(e, tuple)]
    assert init == [("init", 3.0, 0.5, 4, False, inputs(0.0)[0], inputs(0.0)[1])]
    controller.close()


def test_an_fmi2_scalar_named_like_an_array_element_is_taken_by_its_name(fmus):
    plan = gain_plan(fmus, {"k": 2.0}, outputs={**GAIN_OUT, "epr_cmd": "yv[1]"})
    assert plan.outputs[-1].name == "yv[1]" and plan.command_sources[-1] == (2, 0)
    controller = FmuController(fmus["gain2"], plan, 100, {"k": 2.0})
    u = fly(controller, lambda t: [0.25, 0.0], 2)
    np.testing.assert_array_equal(u[:, 2], [5.0, 5.0])
    controller.close()


def test_the_fmi3_array_fmu_flies_its_matrix_law(fmus):
    K = [[0.5, -1.0, 2.0], [1.5, 0.25, -0.75], [3.0, 0.0, 1.0]]
    plan = check_fmu_controller(
        SOURCE, fmus["space3"], SPACE_IN, SPACE_OUT, {"K": K, "flag": True}, 120
    )
    assert plan.fmi_version == "3.0" and [v.shape for v in plan.inputs] == [(3,), ()]
    controller = FmuController(fmus["space3"], plan, 120, {"K": K, "flag": True})
    assert controller.input_names == ("q_rad_s", "theta_rad", "vtas_mps", "fpa_error_rad")

    def inputs(t):
        return np.array([math.cos(t), 0.1 * t, 90.0 + t, -0.02])

    u = fly(controller, inputs, 120)
    rows = np.array([inputs(k / 120) for k in range(120)])
    y = rows[:, :3] @ np.array(K).T + rows[:, 3:]
    # numpy's matrix product in the slave and here: the same 3-term sums, to rounding (1e-14
    # relative).
    np.testing.assert_allclose(u[:, 0], y[:, 0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(u[:, 1], y[:, 2], rtol=1e-14, atol=1e-14)  # Y2[1][0] = y[2]
    np.testing.assert_allclose(u[:, 2], rows[:, :3].sum(axis=1), rtol=1e-14)
    controller.close()


C32_IN = {"u32": "q_rad_s", "u64": "vtas_error_mps"}
C32_OUT = dict(zip(COMMANDS, ("y32", "y64", "yt")))


def test_the_c_fmu_flies_float32_and_float64_variables(fmus):
    plan = check_fmu_controller(SOURCE, fmus["c32"], C32_IN, C32_OUT, {"gain32": 1.5}, 120)
    assert [v.type for v in plan.inputs] == ["Float32", "Float64"]
    controller = FmuController(fmus["c32"], plan, 120, {"gain32": 1.5})

    def inputs(t):
        return [0.1 * math.sin(t), 2.0 - t]

    u = fly(controller, inputs, 240)
    t = np.arange(240) / 120
    # Float32 through and through: the input and the product are rounded to float32, exactly.
    np.testing.assert_array_equal(u[:, 0], np.float32(1.5) * (0.1 * np.sin(t)).astype(np.float32))
    np.testing.assert_array_equal(
        u[:, 1], np.cumsum((2.0 - t) * (1 / 120))
    )  # the same sums in order
    np.testing.assert_array_equal(u[:, 2], t)
    controller.close()


def test_an_error_status_from_c_is_a_controller_failure_with_its_log(fmus):
    plan = check_fmu_controller(SOURCE, fmus["c32"], C32_IN, C32_OUT, {}, 120)
    controller = FmuController(fmus["c32"], plan, 120, {})
    context = controller.new_context([0.0, 0.0])
    context.step(0.0, [0.0, 5.0])
    with pytest.raises(
        ControllerFailure,
        match=r"^FMU CLag32.fmu: fmi3DoStep returned Error "
        r"\(FMU log: u64 = 2e\+06 is too large\) at t = 0.00833333 s$",
    ):
        context.step(1 / 120, [0.0, 2e6])
    context.close()
    context.close()
    controller.close()


def test_a_structural_parameter_resizes_the_arrays_it_sizes(fmus):
    K = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
    parameters = {"K": K, "m": 2}  # the structural parameter after the array it sizes
    inputs = {"u": ["q_rad_s", "theta_rad"], "w": "vtas_mps"}
    plan = check_fmu_controller(SOURCE, fmus["space3"], inputs, SPACE_OUT, parameters, 120)
    assert plan.parameter_by_name["K"].shape == (3, 2) and plan.inputs[0].shape == (2,)
    controller = FmuController(fmus["space3"], plan, 120, parameters)
    u = fly(controller, lambda t: [1.0, -2.0, 0.5], 3)
    np.testing.assert_array_equal(u[:, 0], [1.0 - 4.0 + 0.5] * 3)
    np.testing.assert_array_equal(u[:, 1], [5.0 - 12.0 + 0.5] * 3)
    controller.close()


def test_a_fixed_step_fmu_flies_at_a_rate_whose_period_is_a_multiple_of_its_step(fmus):
    plan = gain_plan(fmus, fmu="fixed2", rate_hz=50)  # 0.02 s = 2 x its 0.01 s
    assert plan.fixed_step_s == pytest.approx(0.01)
    controller = FmuController(fmus["fixed2"], plan, 50, {})
    u = fly(controller, lambda t: [1.0, 1.0], 4)
    np.testing.assert_allclose(u[:, 1], [0.02, 0.04, 0.06, 0.08], rtol=1e-15)
    controller.close()


def test_two_flights_get_two_fresh_instances(fmus):
    controller = FmuController(fmus["gain2"], gain_plan(fmus), 100, {})
    first = controller.new_context([0.0, 1.0])
    for k in range(10):
        first.step(k / 100, [0.0, 1.0])
    second = controller.new_context([0.0, 1.0])
    assert second.step(0.0, [0.0, 1.0])[1] == pytest.approx(0.01, rel=1e-15)  # its own integrator
    assert first.step(0.1, [0.0, 1.0])[1] == pytest.approx(0.11, rel=1e-14)
    inside = str(controller._folder.path)

    def entries():
        return sum(1 for p in sys.path if p.startswith(inside))

    assert entries() == 2  # pythonfmu puts the resources folder on sys.path per instance
    first.close()
    assert entries() == 1  # the one the second instance still flies with stays
    second.close()
    assert entries() == 0
    controller.close()


# ----------------------------------------------------------------------------------------------
# Refusals: (id, FMU, inputs, outputs, parameters, rate, key, words the reason must contain)

G, S = GAIN_IN, SPACE_IN
REFUSALS = [
    (
        "missing file",
        "missing",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["no such FMU file", "nowhere.fmu"],
    ),
    (
        "a directory",
        "dir",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["is a directory", "extracted.fmu"],
    ),
    ("a fifo", "fifo", G, GAIN_OUT, {}, 100, "controller.fmu", ["not a regular file", "pipe.fmu"]),
    (
        "text, not a zip",
        "text",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["notes.fmu", "not a ZIP archive"],
    ),
    (
        "binary garbage",
        "garbage",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["garbage.fmu", "not a ZIP archive"],
    ),
    (
        "truncated archive",
        "truncated",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["truncated.fmu", "not a ZIP"],
    ),
    (
        "damaged member",
        "damaged",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["Damaged.fmu", "damaged", "CRC"],
    ),
    (
        "no model description",
        "nodesc",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["NoDescription.fmu", "no modelDescription.xml"],
    ),
    (
        "malformed xml",
        "badxml",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["BadXml.fmu", "not valid XML"],
    ),
    (
        "schema-invalid",
        "invalid",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["Invalid.fmu", "cannot be read by FMPy"],
    ),
    (
        "FMI 1.0",
        "fmi1",
        {"u_a": "q_rad_s"},
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["Old1.fmu", "FMI 1.0"],
    ),
    (
        "model exchange only",
        "me3",
        {"u": "q_rad_s"},
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["CosimMe3.fmu", "no CoSimulation", "model exchange"],
    ),
    (
        "no linux64 binary",
        "win2",
        G,
        GAIN_OUT,
        {},
        100,
        "controller.fmu",
        ["WinOnly2.fmu", "linux64", "win64"],
    ),
    (
        "no x86_64-linux binary",
        "win3",
        S,
        SPACE_OUT,
        {},
        100,
        "controller.fmu",
        ["WinOnly3.fmu", "x86_64-linux", "x86_64-windows"],
    ),
    (
        "fixed step, period not a multiple",
        "fixed2",
        G,
        GAIN_OUT,
        {},
        120,
        "controller.fmu",
        ["CosimGain2Fixed.fmu", "0.01 s", "1/120", "not a multiple"],
    ),
    # FMI 2.0 variables
    (
        "missing input",
        "gain2",
        {"u_z": "q_rad_s"},
        GAIN_OUT,
        {},
        100,
        "controller.inputs.u_z",
        ["'u_z'", "no variable"],
    ),
    (
        "input that is an output",
        "gain2",
        {"y_gain": "q_rad_s"},
        GAIN_OUT,
        {},
        100,
        "controller.inputs.y_gain",
        ["'y_gain'", "causality 'output'"],
    ),
    (
        "input that is local",
        "gain2",
        {"x_state": "q_rad_s"},
        GAIN_OUT,
        {},
        100,
        "controller.inputs.x_state",
        ["'x_state'", "causality 'local'"],
    ),
    (
        "Integer input",
        "gain2",
        {"i_in": "q_rad_s"},
        GAIN_OUT,
        {},
        100,
        "controller.inputs.i_in",
        ["'i_in'", "Integer", "Real"],
    ),
    (
        "scalar input given a list",
        "gain2",
        {"u_a": ["q_rad_s", "vtas_mps"]},
        GAIN_OUT,
        {},
        100,
        "controller.inputs.u_a",
        ["'u_a'", "scalar"],
    ),
    (
        "missing output",
        "gain2",
        G,
        {**GAIN_OUT, "epr_cmd": "y_thrust"},
        {},
        100,
        "controller.outputs.epr_cmd",
        ["'y_thrust'", "no variable"],
    ),
    (
        "output that is an input",
        "gain2",
        G,
        {**GAIN_OUT, "epr_cmd": "u_c"},
        {},
        100,
        "controller.outputs.epr_cmd",
        ["'u_c'", "causality 'input'"],
    ),
    (
        "Integer output",
        "gain2",
        G,
        {**GAIN_OUT, "epr_cmd": "i_out"},
        {},
        100,
        "controller.outputs.epr_cmd",
        ["'i_out'", "Integer"],
    ),
    (
        "index on a scalar output",
        "gain2",
        G,
        {**GAIN_OUT, "elevator_cmd_rad": "y_gain[0]"},
        {},
        100,
        "controller.outputs.elevator_cmd_rad",
        ["'y_gain'", "scalar"],
    ),
    (
        "missing parameter",
        "gain2",
        G,
        GAIN_OUT,
        {"gain": 1.0},
        100,
        "controller.parameters.gain",
        ["'gain'", "no variable"],
    ),
    (
        "parameter that is an input",
        "gain2",
        G,
        GAIN_OUT,
        {"u_a": 1.0},
        100,
        "controller.parameters.u_a",
        ["'u_a'", "causality 'input'"],
    ),
    (
        "calculated parameter",
        "gain2",
        G,
        GAIN_OUT,
        {"k2": 1.0},
        100,
        "controller.parameters.k2",
        ["'k2'", "calculatedParameter"],
    ),
    (
        "Real parameter given a boolean",
        "gain2",
        G,
        GAIN_OUT,
        {"k": True},
        100,
        "controller.parameters.k",
        ["'k'", "not a number"],
    ),
    (
        "Real parameter given text",
        "gain2",
        G,
        GAIN_OUT,
        {"k": "fast"},
        100,
        "controller.parameters.k",
        ["'k'", "not a number"],
    ),
    (
        "Real parameter not finite",
        "gain2",
        G,
        GAIN_OUT,
        {"k": math.inf},
        100,
        "controller.parameters.k",
        ["'k'", "not finite"],
    ),
    (
        "Integer parameter given a float",
        "gain2",
        G,
        GAIN_OUT,
        {"count": 1.5},
        100,
        "controller.parameters.count",
        ["'count'", "not an integer"],
    ),
    (
        "Integer parameter out of range",
        "gain2",
        G,
        GAIN_OUT,
        {"count": 2**40},
        100,
        "controller.parameters.count",
        ["'count'", "outside its range"],
    ),
    (
        "Boolean parameter given a number",
        "gain2",
        G,
        GAIN_OUT,
        {"enabled": 1},
        100,
        "controller.parameters.enabled",
        ["'enabled'", "Boolean"],
    ),
    (
        "scalar parameter given a list",
        "gain2",
        G,
        GAIN_OUT,
        {"k": [1.0, 2.0]},
        100,
        "controller.parameters.k",
        ["'k'", "scalar"],
    ),
    # FMI 3.0 arrays
    (
        "array input given one signal",
        "space3",
        {**S, "u": "q_rad_s"},
        SPACE_OUT,
        {},
        120,
        "controller.inputs.u",
        ["'u'", "array of shape (3,)"],
    ),
    (
        "array input of the wrong size",
        "space3",
        {**S, "u": ["q_rad_s", "theta_rad"]},
        SPACE_OUT,
        {},
        120,
        "controller.inputs.u",
        ["'u'", "(3,)", "gives 2 signals"],
    ),
    (
        "array sized by the scenario's structural value",
        "space3",
        S,
        SPACE_OUT,
        {"m": 2},
        120,
        "controller.inputs.u",
        ["'u'", "shape (2,)", "gives 3 signals"],
    ),
    (
        "Int32 input",
        "space3",
        {**S, "count_in": "q_rad_s"},
        SPACE_OUT,
        {},
        120,
        "controller.inputs.count_in",
        ["'count_in'", "Int32", "Float64"],
    ),
    (
        "array output without an index",
        "space3",
        S,
        {**SPACE_OUT, "elevator_cmd_rad": "y"},
        {},
        120,
        "controller.outputs.elevator_cmd_rad",
        ["'y'", "array", "y[0]"],
    ),
    (
        "index out of range",
        "space3",
        S,
        {**SPACE_OUT, "elevator_cmd_rad": "y[3]"},
        {},
        120,
        "controller.outputs.elevator_cmd_rad",
        ["'y'", "index 3", "out of range"],
    ),
    (
        "2-D index out of range",
        "space3",
        S,
        {**SPACE_OUT, "stabilizer_cmd_rad": "Y2[0, 2]"},
        {},
        120,
        "controller.outputs.stabilizer_cmd_rad",
        ["'Y2'", "index 2", "out of range"],
    ),
    (
        "too few indices",
        "space3",
        S,
        {**SPACE_OUT, "stabilizer_cmd_rad": "Y2[1]"},
        {},
        120,
        "controller.outputs.stabilizer_cmd_rad",
        ["'Y2'", "2 dimension"],
    ),
    (
        "index on a scalar FMI 3.0 output",
        "space3",
        S,
        {**SPACE_OUT, "epr_cmd": "z[0]"},
        {},
        120,
        "controller.outputs.epr_cmd",
        ["'z'", "scalar"],
    ),
    (
        "matrix of the wrong shape",
        "space3",
        S,
        SPACE_OUT,
        {"K": [[1.0, 2.0, 3.0]]},
        120,
        "controller.parameters.K",
        ["'K'", "(3, 3)", "(1, 3)"],
    ),
    (
        "matrix given a scalar",
        "space3",
        S,
        SPACE_OUT,
        {"K": 1.0},
        120,
        "controller.parameters.K",
        ["'K'", "array"],
    ),
    (
        "ragged matrix",
        "space3",
        S,
        SPACE_OUT,
        {"K": [[1.0, 2.0, 3.0], [1.0], [1.0, 2.0, 3.0]]},
        120,
        "controller.parameters.K",
        ["'K'", "ragged"],
    ),
    (
        "structural parameter given a float",
        "space3",
        S,
        SPACE_OUT,
        {"m": 2.0},
        120,
        "controller.parameters.m",
        ["'m'", "UInt64", "not an integer"],
    ),
    (
        "structural parameter below zero",
        "space3",
        S,
        SPACE_OUT,
        {"m": -1},
        120,
        "controller.parameters.m",
        ["'m'", "outside its range"],
    ),
    (
        "Float32 parameter beyond its range",
        "c32",
        C32_IN,
        C32_OUT,
        {"gain32": 1e39},
        120,
        "controller.parameters.gain32",
        ["'gain32'", "Float32", "beyond its range"],
    ),
    (
        "Float32 input given a list",
        "c32",
        {**C32_IN, "u32": ["q_rad_s"]},
        C32_OUT,
        {},
        120,
        "controller.inputs.u32",
        ["'u32'", "scalar"],
    ),
    (
        "FMI 3.0 Boolean given a number",
        "space3",
        S,
        SPACE_OUT,
        {"flag": 0},
        120,
        "controller.parameters.flag",
        ["'flag'", "Boolean"],
    ),
]


@pytest.mark.parametrize("case", REFUSALS, ids=[c[0] for c in REFUSALS])
def test_a_mapping_the_fmu_cannot_fly_is_refused_naming_the_key_and_the_variable(fmus, case):
    _, fmu, inputs, outputs, parameters, rate_hz, key, words = case
    with pytest.raises(ScenarioError) as info:
        check_fmu_controller(SOURCE, fmus[fmu], inputs, outputs, parameters, rate_hz)
    error = info.value
    assert (error.source, error.key) == (SOURCE, key), str(error)
    for word in words:
        assert word in error.reason, (word, error.reason)
    assert "\n" not in str(error)


# ----------------------------------------------------------------------------------------------
# Failures mid-flight and freeing


def test_an_fmu_error_mid_flight_is_a_controller_failure_with_its_message(fmus):
    for fmu, plan, inputs0 in (
        ("gain2", gain_plan(fmus, {"fail_at": 0.03}), [0.0, 1.0]),
        (
            "space3",
            check_fmu_controller(
                SOURCE, fmus["space3"], SPACE_IN, SPACE_OUT, {"fail_at": 0.03}, 100
            ),
            [0.0, 0.0, 90.0, 0.0],
        ),
    ):
        parameters = {"fail_at": 0.03}
        controller = FmuController(fmus[fmu], plan, 100, parameters)
        context = controller.new_context(inputs0)
        for k in range(3):
            context.step(k / 100, inputs0)
        with pytest.raises(ControllerFailure) as info:
            context.step(0.03, inputs0)
        message = str(info.value)
        assert message.startswith(f"FMU {fmus[fmu].name}: fmi")
        assert "commanded failure at t = 0.03" in message and message.endswith("at t = 0.03 s")
        with pytest.raises(ControllerFailure, match="after it failed"):
            context.step(0.04, inputs0)
        context.close()
        context.close()
        controller.close()


def space_context(fmus, parameters):
    plan = check_fmu_controller(SOURCE, fmus["space3"], SPACE_IN, SPACE_OUT, parameters, 100)
    controller = FmuController(fmus["space3"], plan, 100, parameters)
    return controller, controller.new_context([0.0, 0.0, 90.0, 0.0])


def test_an_error_status_is_freed_without_terminate_and_a_stop_request_is_terminated(fmus):
    controller, context = space_context(fmus, {"error_at": 0.02})
    context.step(0.0, [0.0, 0.0, 90.0, 0.0])
    context.step(0.01, [0.0, 0.0, 90.0, 0.0])
    with pytest.raises(
        ControllerFailure,
        match=r"fmi3DoStep returned Error \(FMU log: commanded error "
        r"status at t = 0.02\) at t = 0.02 s",
    ):
        context.step(0.02, [0.0, 0.0, 90.0, 0.0])
    gc.collect()
    mark = len(events("cosim_space3"))
    context.close()  # after fmi3Error the standard allows fmi3FreeInstance, not fmi3Terminate
    gc.collect()
    assert events("cosim_space3")[mark:] == ["freed"]
    controller.close()

    controller, context = space_context(fmus, {"stop_at": 0.01})
    context.step(0.0, [0.0, 0.0, 90.0, 0.0])
    with pytest.raises(ControllerFailure, match=r"asked to end the simulation .* at t = 0.01 s"):
        context.step(0.01, [0.0, 0.0, 90.0, 0.0])
    gc.collect()
    mark = len(events("cosim_space3"))
    context.close()
    gc.collect()
    assert events("cosim_space3")[mark:] == ["terminate", "freed"]
    controller.close()


def test_a_non_finite_command_is_a_controller_failure_naming_the_output(fmus):
    controller = FmuController(
        fmus["gain2"], gain_plan(fmus, {"nan_at": 0.02}), 100, {"nan_at": 0.02}
    )
    context = controller.new_context([1.0, 1.0])
    context.step(0.0, [1.0, 1.0])
    context.step(0.01, [1.0, 1.0])
    with pytest.raises(ControllerFailure, match=r"non-finite output y_gain = nan at t = 0.02 s"):
        context.step(0.02, [1.0, 1.0])
    context.close()
    controller.close()


def test_an_fmu_that_fails_to_initialize_is_a_controller_failure_and_is_freed(fmus):
    controller = FmuController(
        fmus["gain2"], gain_plan(fmus, {"fail_at": -1.0}), 100, {"fail_at": -1.0}
    )
    with pytest.raises(ControllerFailure, match=r"refuses to initialize.*during initialization"):
        controller.new_context([0.0, 0.0])
    controller.close()


def test_close_terminates_and_frees_once_and_removes_the_extracted_fmu(fmus):
    controller = FmuController(fmus["gain2"], gain_plan(fmus), 100, {})
    folder = controller._folder.path
    assert (folder / "modelDescription.xml").is_file()
    context = controller.new_context([0.0, 0.0])
    context.step(0.0, [0.0, 0.0])
    gc.collect()  # slaves of earlier tests, already freed, are collected here, not after the mark
    mark = len(events("cosim_gain2"))
    context.close()
    gc.collect()  # the Python slave holds reference cycles of its own: freed on collection
    assert events("cosim_gain2")[mark:] == ["terminate", "freed"]
    context.close()
    gc.collect()
    assert events("cosim_gain2")[mark:] == ["terminate", "freed"]  # the second close is a no-op
    with pytest.raises(ControllerFailure, match="after it was closed"):
        context.step(0.01, [0.0, 0.0])
    controller.close()
    assert not folder.exists()
    assert not [p for p in sys.path if str(folder) in p]  # pythonfmu's sys.path entry went with it
    controller.close()
    with pytest.raises(RuntimeError, match="closed"):
        controller.new_context([0.0, 0.0])


def test_what_is_never_closed_is_freed_on_garbage_collection(fmus):
    plan = check_fmu_controller(SOURCE, fmus["space3"], SPACE_IN, SPACE_OUT, {}, 120)
    controller = FmuController(fmus["space3"], plan, 120, {})
    folder = controller._folder.path
    context = controller.new_context([0.0, 0.0, 90.0, 0.0])
    context.step(0.0, [0.0, 0.0, 90.0, 0.0])
    gc.collect()
    mark = len(events("cosim_space3"))
    del context
    gc.collect()
    assert events("cosim_space3")[mark:] == ["terminate", "freed"]
    assert folder.exists()
    del controller
    gc.collect()
    assert not folder.exists()


def test_a_context_keeps_the_extracted_fmu_while_it_flies(fmus):
    controller = FmuController(fmus["gain2"], gain_plan(fmus), 100, {})
    folder = controller._folder.path
    context = controller.new_context([0.0, 0.0])
    del controller
    gc.collect()
    assert folder.exists()
    assert context.step(0.0, [1.0, 0.0])[0] == builders.GAIN_K
    del context
    gc.collect()
    assert not folder.exists()


def test_the_controller_takes_only_the_plan_it_was_checked_with(fmus):
    plan = gain_plan(fmus, {"k": 1.0})
    with pytest.raises(ValueError, match="100 Hz"):
        FmuController(fmus["gain2"], plan, 120, {"k": 1.0})
    with pytest.raises(ValueError, match="parameters"):
        FmuController(fmus["gain2"], plan, 100, {"offset": 1.0})
    controller = FmuController(fmus["gain2"], plan, 100, {"k": 1.0})
    with pytest.raises(ValueError, match="3 initial inputs for the 2 inputs"):
        controller.new_context([0.0, 0.0, 0.0])
    controller.close()


# ----------------------------------------------------------------------------------------------
# On the airframe


def test_an_fmu_failing_mid_flight_on_the_airframe_fails_the_run_keeps_the_data_and_is_freed(
    fmus, tmp_path
):
    """``kind = "fmu"`` end to end: the mapping is checked by the assembly, the airframe flies
    the FMU (zero gain: the trim commands), and the FMU's error at 1 s ends the run as failed with
    its message, the rows before it kept and the instance freed."""
    from cosim.config.scenario import load_scenario
    from cosim.infra.outcomes import RunStatus
    from cosim.runs.runner import fly_in_process

    path = tmp_path / "fmu_case.toml"
    path.write_text(f"""
[scenario]
name = "fmu_case"
verifies = "an FMU controller that fails mid-flight"
duration_s = 3.0

[controller]
kind = "fmu"
fmu = "{fmus["gain2"]}"
[controller.inputs]
u_a = "q_rad_s"
u_b = "fpa_error_rad"
[controller.outputs]
elevator_cmd_rad = "y_gain"
stabilizer_cmd_rad = "y_gain"
epr_cmd = "y_gain"
[controller.parameters]
k = 0.0
fail_at = 1.0
""")
    scenario = load_scenario(path)
    assert scenario.controller.kind == "fmu" and len(scenario.controller.sha256) == 64
    before, instantiated = (
        events("cosim_gain2").count("freed"),
        events("cosim_gain2").count("instantiate"),
    )
    # In this process (an FMU flies in a forked child otherwise: cosim.runs.contained), so the
    # instances it made are counted here.
    flown = fly_in_process(scenario, progress=False)
    assert flown.outcome.status is RunStatus.FAILED
    assert "controller failure at t = 1.000 s: FMU" in flown.outcome.reason
    assert "commanded failure" in flown.outcome.reason
    table = flown.table
    assert math.isclose(table["time_s"].iloc[-1], 1.0 - 1.0 / 120)
    np.testing.assert_array_equal(table["ctrl.elevator_rad"], flown.trim.elevator_rad)
    # The airframe's flight and its two twins each had their own instance, and none outlives the
    # run (the failing one refused its step with fmi2Discard: it is terminated and freed too).
    gc.collect()
    assert "Discard" in flown.outcome.reason
    assert events("cosim_gain2").count("instantiate") - instantiated == 3
    assert events("cosim_gain2").count("freed") - before == 3
