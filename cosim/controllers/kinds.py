"""Load, check and build the controller a scenario's ``[controller]`` spec asks for.

:func:`prepare_controller` loads what a kind refers to once (an FMU's check plan, a user's class
constructed) into a :class:`ControllerRecipe`; its :meth:`~ControllerRecipe.build` makes the
controller about a trim, as often as the flights need.

Every kind comes out as a :class:`~cosim.controllers.protocol.Controller` speaking absolute values:
the paper's law and the state-space kind fold the trim into their matrices; a user's class and an
FMU that speak deviations are wrapped in :class:`~cosim.controllers.signals.DeviationController`.
"""

from dataclasses import dataclass
from pathlib import Path

from cosim.config.fields import DEFAULT_AIRSPEED_FILTER_TAU_S
from cosim.config.names import COMMAND_COLUMNS
from cosim.controllers.protocol import SIGNAL_NAMES
from cosim.controllers.signals import DeviationController
from cosim.infra.errors import ControllerFailure, ScenarioError
from cosim.infra.user_code import call_at_load, load_object


@dataclass(frozen=True)
class ControllerRecipe:
    """A scenario's controller, loaded and checked once: what :meth:`build` needs for any trim.

    Attributes
    ----------
    spec : a spec of :mod:`cosim.config.controller_specs`
    design : dict
        The paper's design arrays (its law reads them; other kinds ignore them).
    rate_hz : int
        The controller rate (Hz).
    input_names : tuple of str
        The signals the controller reads, in its order (known before it is built).
    fmu_plan : FmuPlan or None
        The FMU kind's checked plan (:func:`cosim.controllers.fmu_check.check_fmu_controller`).
    user_object : object or None
        The python kind's instance, constructed once (``Class(rate_hz=..., **options)``).
    diagnostic_names : tuple of str
        The python kind's diagnostics, as read and checked at load (never read again: a property
        may answer differently the second time).
    """

    spec: object
    design: dict
    rate_hz: int
    input_names: tuple
    fmu_plan: object = None
    user_object: object = None
    diagnostic_names: tuple = ()

    def build(self, trim, vtas_ref_mps=None):
        """The controller (a :class:`~cosim.controllers.protocol.Controller`) about ``trim``."""
        spec, rate_hz = self.spec, self.rate_hz
        if spec.kind == "ism_uio":
            from cosim.controllers.ism_uio import IsmUioController

            # rho_authority: the assembly has put the sized rho in spec.rho; adaptive, it is the
            # cap.
            capped = spec.adaptive_rho and getattr(spec, "rho_authority", None) is not None
            return IsmUioController.from_design(
                self.design,
                trim,
                rate_hz,
                rho=spec.rho,
                delta=spec.delta,
                mode=spec.mode,
                vtas_ref_mps=vtas_ref_mps,
                rho_max=spec.rho if capped else None,
            )
        if spec.kind == "statespace":
            from cosim.controllers.statespace import StateSpaceController

            return StateSpaceController.from_spec(spec, trim, rate_hz)
        if spec.kind == "python":
            inner = UserController(
                self.user_object,
                spec.class_ref,
                rate_hz=rate_hz,
                input_names=self.input_names,
                diagnostic_names=self.diagnostic_names,
            )
        else:
            from cosim.controllers.fmu import FmuController

            inner = FmuController(
                Path(spec.fmu_path), self.fmu_plan, int(rate_hz), spec.parameter_map()
            )
        return DeviationController(inner, trim) if spec.signals == "deviation" else inner


def prepare_controller(spec, design, rate_hz, source=""):
    """Load and check the controller ``spec`` asks for, once (``source``: the scenario file, for
    errors): the FMU checked against its mapping, the user's class imported and constructed.

    Raises ScenarioError when it cannot fly.
    """
    rate_hz = int(rate_hz)
    if spec.kind == "ism_uio":
        from cosim.controllers.ism_uio import IsmUioController

        return ControllerRecipe(spec, design, rate_hz, tuple(IsmUioController.input_names))
    if spec.kind == "statespace":
        return ControllerRecipe(spec, design, rate_hz, tuple(spec.inputs))
    if spec.kind == "python":
        obj, names, diagnostics = load_user_class(spec, str(source), rate_hz)
        return ControllerRecipe(
            spec, design, rate_hz, names, user_object=obj, diagnostic_names=diagnostics
        )
    if spec.kind == "fmu":
        from cosim.controllers.fmu_check import check_fmu_controller

        plan = check_fmu_controller(
            str(source),
            Path(spec.fmu_path),
            spec.input_map(),
            spec.output_map(),
            spec.parameter_map(),
            rate_hz,
        )
        return ControllerRecipe(spec, design, rate_hz, tuple(plan.input_names), fmu_plan=plan)
    raise ValueError(f"unknown controller kind {spec.kind!r}")


def build_controller(spec, design, trim, rate_hz, vtas_ref_mps=None, source=""):
    """The controller of ``spec`` sampled at ``rate_hz`` (Hz) about ``trim``, loaded and built in
    one go (:func:`prepare_controller`, then :meth:`ControllerRecipe.build`)."""
    recipe = prepare_controller(spec, design, rate_hz, source)
    return recipe.build(trim, vtas_ref_mps=vtas_ref_mps)


class UserController:
    """A user's class (``kind = "python"``) as the loop flies it: whatever its ``new_context`` or
    ``step`` raises ends the run as "failed" with the class named (a user's code failing is a run
    outcome, not a harness bug), and a context without ``close`` needs none. Its rate, inputs and
    diagnostics are those :func:`load_user_class` read and checked once."""

    def __init__(self, obj, name, rate_hz, input_names, diagnostic_names=()):
        self.obj, self.name = obj, name
        self.rate_hz = rate_hz
        self.input_names = tuple(input_names)
        self.diagnostic_names = tuple(diagnostic_names)

    def new_context(self, inputs0):
        try:
            return _UserContext(self.obj.new_context(list(inputs0)), self.name)
        except Exception as exc:  # a user's code
            raise ControllerFailure(
                f"{self.name}.new_context raised {type(exc).__name__}: {exc}"
            ) from exc


class _UserContext:
    __slots__ = ("inner", "name")

    def __init__(self, inner, name):
        self.inner, self.name = inner, name

    def step(self, t_s, inputs):
        try:
            return list(self.inner.step(t_s, inputs))
        except Exception as exc:  # a user's code
            raise ControllerFailure(f"{self.name} step raised {type(exc).__name__}: {exc}") from exc

    def close(self):
        close = getattr(self.inner, "close", None)
        if close is not None:
            close()


def describe(controller, spec):
    """What the manifest says of the controller flown (JSON-ready)."""
    info = {
        "kind": spec.kind,
        "rate_hz": int(controller.rate_hz),
        "inputs": list(controller.input_names),
        "diagnostics": list(getattr(controller, "diagnostic_names", ())),
    }
    if spec.kind == "ism_uio":
        info.update(
            mode=controller.mode,
            rho=controller.rho,
            delta=controller.delta,
            discretization="exact zero-order hold on measurements and reference (expm)",
        )
    else:
        info["signals"] = spec.signals
    if spec.kind == "statespace":
        info["discretization"] = (
            "exact zero-order hold on the inputs (expm)"
            if spec.dt_s is None
            else f"discrete system, dt = {spec.dt_s:g} s"
        )
    if spec.kind == "fmu":
        info.update(fmu=spec.fmu_path, sha256=spec.sha256)
    if spec.kind == "python":
        info["class"] = spec.class_ref
    if getattr(spec, "airspeed", None) == "complementary":
        info["airspeed"] = {
            "source": "complementary filter: air data below 1/tau, inertial along-track "
            "acceleration above (cosim/sim/loop.py _airspeed_filter); recorded as filt.vtas_mps",
            "tau_s": spec.airspeed_filter_tau_s or DEFAULT_AIRSPEED_FILTER_TAU_S,
        }
    if getattr(spec, "rho_authority", None) is not None:
        info["rho_authority"] = {
            "fraction": spec.rho_authority,
            "note": "rho (or the adaptive rho's cap) is this fraction of the largest rho whose "
            "sliding term alone keeps every surface within its travel from trim",
        }
    cutoff_hz = getattr(spec, "input_filter_hz", None)
    if cutoff_hz is not None:  # the loop's filter on the measured inputs (cosim/sim/loop.py)
        signals = getattr(spec, "input_filter_signals", None)
        info["input_filter"] = {
            "cutoff_hz": cutoff_hz,
            "signals": "every measured input" if signals is None else list(signals),
            "form": "first order, y_f[k] = a y_f[k-1] + (1 - a) y[k], "
            "a = exp(-2 pi f_c / rate_hz); recorded as filt.*",
        }
    return info


# ----------------------------------------------------------------------------------------------
# python


def load_user_class(spec, source, rate_hz):
    """Import and construct the user's class once; read and check what the loop will use of it
    (each attribute read once: a property that raises, or answers oddly, is refused here, not met
    mid-flight). Anything the user's code raises here, ``sys.exit`` included, is a ScenarioError.

    Returns
    -------
    (obj, input_names, diagnostic_names) : object, tuple of str, tuple of str
    """
    key, ref = "controller.class", spec.class_ref
    cls = load_object(ref, spec.source_dir, source, key)
    if not isinstance(cls, type):
        raise ScenarioError(source, key, f"{ref} is not a class")
    obj = call_at_load(
        lambda: cls(rate_hz=rate_hz, **spec.option_map()),
        source,
        "controller.options",
        f"{ref}(rate_hz={rate_hz}, **options)",
    )
    _absent = object()
    values = {}
    for attr in ("rate_hz", "input_names", "new_context", "diagnostic_names"):
        values[attr] = call_at_load(
            lambda attr=attr: getattr(obj, attr, _absent), source, key, f"reading {ref}.{attr}"
        )
    missing = [a for a in ("rate_hz", "input_names", "new_context") if values[a] is _absent]
    if missing:
        raise ScenarioError(
            source,
            key,
            f"{ref} does not implement the Controller "
            f"protocol: no {', '.join(missing)} (see cosim/controllers/protocol.py)",
        )
    rate = values["rate_hz"]
    if isinstance(rate, bool) or not isinstance(rate, (int, float)):
        raise ScenarioError(source, key, f"{ref}.rate_hz is {rate!r:.80}, not a number of Hz")
    if rate != rate_hz:
        raise ScenarioError(
            source,
            key,
            f"{ref} runs at {rate} Hz; the scenario's controller rate is {rate_hz} Hz",
        )
    names = _names(values["input_names"], ref, "input_names", source)
    bad = [n for n in names if n not in SIGNAL_NAMES]
    if bad or len(set(names)) != len(names):
        raise ScenarioError(
            source,
            key,
            f"{ref}.input_names must be distinct "
            f"signals of {', '.join(SIGNAL_NAMES)}; got {list(names)}",
        )
    diag = values["diagnostic_names"]
    diag = () if diag is _absent else _names(diag, ref, "diagnostic_names", source)
    check_diagnostic_names(diag, source, key, f"{ref}.diagnostic_names")
    return obj, names, diag


def _names(value, ref, attr, source):
    """A user's sequence of names as a tuple of str; a ScenarioError when it is none (a number, a
    bare string, a sequence holding other things)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise ScenarioError(
            source,
            "controller.class",
            f"{ref}.{attr} is {value!r:.80}, not a list or tuple of names",
        )
    if not all(isinstance(n, str) for n in value):
        raise ScenarioError(
            source, "controller.class", f"{ref}.{attr} holds {list(value)!r:.80}, not only names"
        )
    return tuple(value)


def check_diagnostic_names(names, source, key, what):
    """Diagnostics are recorded as ``ctrl.<name>`` beside the commands (``ctrl.elevator_rad``,
    ``ctrl.stabilizer_rad``, ``ctrl.epr``): distinct identifiers, none a command's column (a
    diagnostic named ``epr`` would be a second ``ctrl.epr``, a table that cannot be written)."""
    if not all(n.isidentifier() for n in names) or len(set(names)) != len(names):
        raise ScenarioError(source, key, f"{what} must be distinct identifiers; got {list(names)}")
    taken = [n for n in names if n in COMMAND_COLUMNS]
    if taken:
        raise ScenarioError(
            source,
            key,
            f"{what} names {taken[0]!r}, the recorded column of a command (ctrl.{taken[0]}); "
            f"choose another name (taken: {', '.join(COMMAND_COLUMNS)})",
        )
