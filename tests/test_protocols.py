"""The block contracts: the shipped plants and controller satisfy their protocols, both plants
refuse an unknown surface with the one error type, and the loop knows the protocols alone."""

import ast
import inspect
from types import SimpleNamespace

import pytest

from cosim import PROJECT_ROOT
from cosim.controllers import protocol as controller_protocol
from cosim.controllers.ism_uio import IsmUioController
from cosim.infra.errors import UnknownSurfaceError
from cosim.plants import protocol as plant_protocol
from cosim.plants.jsbsim_plant import JSBSimPlant
from cosim.plants.linear_plant import LinearPlant

TRIM = SimpleNamespace(
    mass_kg=263000.0,
    vtas_mps=92.6,
    altitude_m=600.0,
    alpha_rad=0.07,
    theta_rad=0.07,
    fpa_rad=0.0,
    elevator_rad=0.0,
    stabilizer_rad=0.01,
    epr=1.2,
)


@pytest.fixture(scope="module")
def design():
    from cosim.design import build_design

    return build_design("paper").data


@pytest.fixture(scope="module")
def airframe():
    with JSBSimPlant() as plant:
        yield plant


def _members(proto):
    """The protocol's own methods and properties (not the ones typing.Protocol brings)."""
    return {
        name: value
        for name, value in vars(proto).items()
        if (callable(value) or isinstance(value, property)) and not name.startswith("_")
    }


def _parameters(fn):
    return [
        p.name
        for p in inspect.signature(fn).parameters.values()
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
    ]


def _check_signatures(obj, proto):
    """Every method of ``proto`` exists on ``obj`` with the same positional parameter names."""
    members = _members(proto)
    assert members, proto  # guards against checking nothing
    for name, member in members.items():
        impl = getattr(type(obj), name)
        if isinstance(member, property):
            assert isinstance(impl, property), name
            continue
        assert _parameters(impl) == _parameters(member), (type(obj).__name__, name)


def test_both_plants_satisfy_the_plant_protocol(design, airframe):
    linear = LinearPlant(design, TRIM, 120)
    for plant in (airframe, linear):
        assert isinstance(plant, plant_protocol.Plant)
        _check_signatures(plant, plant_protocol.Plant)
    assert isinstance(linear, plant_protocol.LockstepModel)
    _check_signatures(linear, plant_protocol.LockstepModel)
    # Presence is what isinstance checks: an object lacking a hook is refused.
    assert not isinstance(SimpleNamespace(rate_hz=120, step=lambda: None), plant_protocol.Plant)


@pytest.mark.parametrize("mode", ["fixed", "adaptive"])
def test_the_ism_uio_controller_satisfies_the_controller_protocol(design, mode):
    ctrl = IsmUioController.from_design(design, TRIM, 60, mode=mode)
    assert isinstance(ctrl, controller_protocol.Controller)
    _check_signatures(ctrl, controller_protocol.Controller)
    assert isinstance(ctrl, controller_protocol.ZeroCopyController)
    _check_signatures(ctrl, controller_protocol.ZeroCopyController)
    inputs0 = [0.0, TRIM.vtas_mps, TRIM.theta_rad, TRIM.fpa_rad]
    context = ctrl.new_context(inputs0)
    assert isinstance(context, controller_protocol.ControllerContext)
    assert "x_r" in ctrl.state_names and len(context.state) == len(ctrl.state_names)
    # The protocol's step is the loop's stepper: [commands, sigma], the same numbers.
    fast = ctrl.flight_context(inputs0)
    step = ctrl.stepper(fast)
    for k in range(5):
        inputs = [0.01 * k, TRIM.vtas_mps + 0.1 * k, TRIM.theta_rad, TRIM.fpa_rad + 0.01]
        res = context.step(k / 60, inputs)
        assert res[:3] == list(step(*inputs)) and res[3:] == fast.sigma.tolist()
        assert len(res) == 3 + len(ctrl.diagnostic_names)


def test_both_plants_refuse_an_unknown_surface_with_one_error(design, airframe):
    linear = LinearPlant(design, TRIM, 120)
    for plant in (airframe, linear):
        for call in (
            lambda: plant.surface_limits("rudder"),
            lambda: plant.set_stuck("rudder", True),
            lambda: plant.set_effectiveness("rudder", 0.5),
        ):
            with pytest.raises(UnknownSurfaceError, match="rudder"):
                call()
    # What callers caught before (KeyError from the linear plant, ValueError from the airframe)
    # still catches it.
    with pytest.raises(KeyError):
        linear.set_stuck("rudder", True)
    with pytest.raises(ValueError):
        airframe.set_stuck("rudder", True)


def test_the_loop_imports_no_concrete_plant_or_controller():
    tree = ast.parse((PROJECT_ROOT / "cosim" / "sim" / "loop.py").read_text(encoding="utf-8"))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module)
        elif isinstance(node, ast.Import):
            imported.update(alias.name for alias in node.names)
    assert "cosim.plants.interface" in imported  # guards against finding no imports
    concrete = {
        "cosim.plants.jsbsim_plant",
        "cosim.plants.linear_plant",
        "cosim.controllers.ism_uio",
        "jsbsim",
    }
    assert imported & concrete == set()
    source = (PROJECT_ROOT / "cosim" / "sim" / "loop.py").read_text(encoding="utf-8")
    assert "__func__" not in source and "__name__ ==" not in source
