"""The parsed ``[controller]`` table, one frozen spec per kind, with its files read and checked.

A spec holds values only (numbers, names, paths), so a scenario pickles to a campaign's workers and
hashes with what it flies: a state-space file's matrices and an FMU's SHA-256 are part of the
scenario's hash. A state-space kind's system (file or function) is read here, since its matrices
are values the scenario hashes; a class or an FMU is loaded and checked by the assembly
(:mod:`cosim.runs.assemble`), once, before anything flies. A problem is a :class:`ScenarioError`
naming the key.
"""

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.config.controller_models import (
    COMMAND_NAMES,
    SIGNAL_NAMES,
    IsmUioTable,
)
from cosim.config.fields import record_of
from cosim.infra.errors import ScenarioError
from cosim.infra.files import not_regular, read_toml
from cosim.infra.user_code import call_at_load, load_object


def _mode(spec):
    """The law's mode: "adaptive" for adaptive_rho, "linear" for rho = 0, else "fixed"."""
    if spec.adaptive_rho:
        return "adaptive"
    return "linear" if spec.rho == 0.0 else "fixed"


#: The paper's law's spec: the ``kind = "ism_uio"`` table's fields, generated from
#: :class:`~cosim.config.controller_models.IsmUioTable` (a key added there is here). ``gains`` is
#: None exactly when a design ``artifact`` is given; ``mode`` is the law's mode rule, written once.
ControllerSpec = record_of(
    "ControllerSpec",
    __name__,
    [IsmUioTable],
    namespace={"mode": property(_mode)},
    doc="The paper's law: which gains and smoothing (the ``[controller]`` table of kind "
    "``ism_uio``, as parsed); ``mode``: adaptive, linear (rho = 0) or fixed.",
)


@dataclass(frozen=True)
class StateSpaceSpec:
    """A linear controller ``x' = A x + B u, y = C x + D u`` (or ``x[k+1] = ...``), u the input
    signals in ``inputs`` order, y the commands in ``outputs`` order. ``dt_s`` is None for
    continuous time. ``nonlinear`` names a ``module:function`` returning a python-control
    NonlinearIOSystem,
    rebuilt where it flies (its matrices are then empty)."""

    signals: str
    inputs: tuple
    outputs: tuple
    A: tuple
    B: tuple
    C: tuple
    D: tuple
    dt_s: float | None
    x0: tuple
    system: str | None = None
    nonlinear: str | None = None
    source_dir: str = ""
    input_filter_hz: float | None = None  # as ControllerSpec's
    input_filter_signals: tuple | None = None
    kind: str = "statespace"
    airspeed: str | None = None  # as ControllerSpec's
    airspeed_filter_tau_s: float | None = None


@dataclass(frozen=True)
class PythonSpec:
    """A user's class implementing the Controller protocol: ``module:Class``, constructed as
    ``Class(rate_hz=..., **options)`` once per run (the scenario's folder on the import path)."""

    signals: str
    class_ref: str
    options: tuple = ()  # ((name, value), ...): hashable, like every spec
    source_dir: str = ""
    input_filter_hz: float | None = None  # as ControllerSpec's
    input_filter_signals: tuple | None = None
    kind: str = "python"
    airspeed: str | None = None  # as ControllerSpec's
    airspeed_filter_tau_s: float | None = None

    def option_map(self):
        return {name: _lists(value) for name, value in self.options}


@dataclass(frozen=True)
class FmuSpec:
    """An FMI co-simulation FMU: its file (as written, and resolved), SHA-256, and the mappings."""

    signals: str
    fmu: str  # as the scenario wrote it
    fmu_path: str  # resolved against the scenario's folder (where, not what: not hashed)
    sha256: str
    inputs: tuple  # ((variable, signal | (signals...)), ...)
    outputs: tuple  # ((command, "var" | "var[i]"), ...)
    parameters: tuple  # ((variable, value), ...)
    input_filter_hz: float | None = None  # as ControllerSpec's
    input_filter_signals: tuple | None = None
    kind: str = "fmu"
    airspeed: str | None = None  # as ControllerSpec's
    airspeed_filter_tau_s: float | None = None

    def input_map(self):
        return {var: (list(sig) if isinstance(sig, tuple) else sig) for var, sig in self.inputs}

    def output_map(self):
        return dict(self.outputs)

    def parameter_map(self):
        return {var: _lists(value) for var, value in self.parameters}


#: Spec fields that say where a kind's files are, not what flies: left out of the scenario's hash
# (like : its ``source``), so a scenario copied elsewhere with its files keeps its hash.
WHERE_FIELDS = ("source_dir", "fmu_path")


def _tuples(value):
    return tuple(_tuples(v) for v in value) if isinstance(value, (list, tuple)) else value


def _lists(value):
    return [_lists(v) for v in value] if isinstance(value, tuple) else value


def _filter_fields(table):
    """The input filter's keys of a ``[controller]`` table (every kind has them), as spec fields."""
    signals = table.input_filter_signals
    return {
        "input_filter_hz": table.input_filter_hz,
        "input_filter_signals": None if signals is None else tuple(signals),
        "airspeed": table.airspeed,
        "airspeed_filter_tau_s": table.airspeed_filter_tau_s,
    }


def build_spec(table, source, rate_hz):
    """The spec of a validated ``[controller]`` table (``source``: the scenario file)."""
    if table.kind == "ism_uio":
        weights = (
            None
            if table.allocation_weights is None
            else tuple(float(w) for w in table.allocation_weights)
        )
        return ControllerSpec(
            gains=None if table.artifact is not None else (table.gains or "paper"),
            rho=table.rho,
            delta=table.delta,
            adaptive_rho=table.adaptive_rho,
            artifact=table.artifact,
            allocation_weights=weights,
            gain_bound=table.gain_bound,
            gamma_slack=table.gamma_slack,
            airspeed_gain_bound=table.airspeed_gain_bound,
            autothrottle=table.autothrottle,
            rho_authority=table.rho_authority,
            allocation=table.allocation,
            allocation_split_tau_s=table.allocation_split_tau_s,
            **_filter_fields(table),
        )
    folder = Path(source).resolve().parent if source else Path.cwd()
    if table.kind == "statespace":
        return _statespace(table, source, folder, rate_hz)
    if table.kind == "python":
        spec = PythonSpec(
            signals=table.signals,
            class_ref=table.class_,
            options=tuple((k, _tuples(v)) for k, v in table.options.items()),
            source_dir=str(folder),
            **_filter_fields(table),
        )
        return spec
    return _fmu(table, source, folder, rate_hz)


# ----------------------------------------------------------------------------------------------
# statespace


def _statespace(table, source, folder, rate_hz):
    period = 1.0 / rate_hz
    nonlinear = None
    inputs, outputs = table.inputs, table.outputs
    if table.system is None:
        mats = {k: getattr(table, k) for k in "ABCD"}
        time = table.time or "continuous"
        dt = table.dt_s if time == "discrete" else None
        if time == "discrete" and dt is None:
            dt = period
        origin = "controller"
    elif ":" in table.system and not table.system.endswith((".toml", ".npz")):
        mats, dt, nonlinear, f_in, f_out = _system_function(table.system, source, folder)
        inputs, outputs = _names_from(inputs, outputs, f_in, f_out, source, "controller.system")
        origin = "controller.system"
    else:
        mats, dt, f_in, f_out = _system_file(folder / table.system, source)
        inputs, outputs = _names_from(inputs, outputs, f_in, f_out, source, "controller.system")
        origin = "controller.system"
        if table.time is not None and (table.time == "discrete") != (dt is not None):
            raise ScenarioError(
                source,
                "controller.time",
                f"is {table.time!r} but {table.system} is "
                f"{'discrete' if dt is not None else 'continuous'}",
            )
    m = len(inputs)
    if nonlinear is None:
        arrays = _check_shapes(mats, m, source, origin)
        nx = arrays["A"].shape[0]
    else:
        arrays, nx = {k: np.zeros((0, 0)) for k in "ABCD"}, nonlinear[1]
        if nonlinear[2] != m or nonlinear[3] != len(COMMAND_NAMES):
            raise ScenarioError(
                source,
                "controller.system",
                f"{table.system} has {nonlinear[2]} inputs and "
                f"{nonlinear[3]} outputs; the scenario maps {m} signals to 3 commands",
            )
    if dt is not None and not math.isclose(dt, period, rel_tol=1e-9):
        raise ScenarioError(
            source,
            "controller.dt_s" if origin == "controller" else origin,
            f"a discrete system's dt ({dt:g} s) must equal the controller period "
            f"1/timing.controller_rate_hz = {period:g} s",
        )
    x0 = tuple(float(v) for v in (table.x0 or [0.0] * nx))
    if len(x0) != nx:
        raise ScenarioError(
            source, "controller.x0", f"has {len(x0)} entries; the system has {nx} states"
        )
    return StateSpaceSpec(
        signals=table.signals,
        inputs=tuple(inputs),
        outputs=tuple(outputs),
        A=_tuples(arrays["A"].tolist()),
        B=_tuples(arrays["B"].tolist()),
        C=_tuples(arrays["C"].tolist()),
        D=_tuples(arrays["D"].tolist()),
        dt_s=dt,
        x0=x0,
        system=table.system,
        nonlinear=None if nonlinear is None else table.system,
        source_dir=str(folder),
        **_filter_fields(table),
    )


def _names_from(inputs, outputs, f_in, f_out, source, key):
    """The scenario's signal names, or the system's own (a file's ``inputs``/``outputs``)."""
    for name, given, own in (("inputs", inputs, f_in), ("outputs", outputs, f_out)):
        if given is not None and own is not None and list(given) != list(own):
            raise ScenarioError(
                source,
                f"controller.{name}",
                f"{list(given)} differs from the system's own {name} {list(own)}",
            )
    inputs = inputs if inputs is not None else f_in
    outputs = outputs if outputs is not None else f_out
    if inputs is None:
        raise ScenarioError(
            source, "controller.inputs", "required: the system does not name its inputs"
        )
    if outputs is None:
        raise ScenarioError(
            source, "controller.outputs", "required: the system does not name its outputs"
        )
    bad = [n for n in inputs if n not in SIGNAL_NAMES]
    if bad:
        raise ScenarioError(
            source, key, f"input {bad[0]!r} is not a signal; known: {', '.join(SIGNAL_NAMES)}"
        )
    if sorted(outputs) != sorted(COMMAND_NAMES) or len(set(inputs)) != len(inputs):
        raise ScenarioError(
            source,
            key,
            f"outputs must name each command once ({', '.join(COMMAND_NAMES)}) "
            f"and inputs each signal at most once, not {list(outputs)} / {list(inputs)}",
        )
    return list(inputs), list(outputs)


def _check_shapes(mats, m, source, origin):
    """A, B, C, D as float arrays of consistent shapes (missing A, B, C: a static gain)."""
    arrays = {}
    for k in "ABCD":
        value = mats.get(k)
        if value is None:
            continue
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(
                source,
                f"{origin}.{k}" if origin == "controller" else origin,
                f"{k} is not a numeric matrix (rows of equal length)",
            ) from None
        if arr.ndim == 1 and arr.size == 0:
            arr = arr.reshape(0, 0)
        if arr.ndim != 2 or not np.isfinite(arr).all():
            raise ScenarioError(
                source,
                f"{origin}.{k}" if origin == "controller" else origin,
                f"{k} must be a finite matrix (rows of numbers)",
            )
        arrays[k] = arr
    if "D" not in arrays:
        raise ScenarioError(source, origin, "the system has no D matrix")
    given = [k for k in "ABC" if k in arrays]
    if given and len(given) != 3:
        raise ScenarioError(
            source,
            f"controller.{'ABC'[len(given)] if 'A' in given else 'A'}",
            "a dynamic controller needs A, B and C (a static gain only D)",
        )
    nx = arrays["A"].shape[0] if "A" in arrays else 0
    if max(nx, m) > MAX_SYSTEM_ORDER:
        raise ScenarioError(
            source,
            origin,
            f"the system has {nx} states and {m} inputs; at most {MAX_SYSTEM_ORDER} each "
            "(a controller step is a matrix-vector product per tick)",
        )
    want = {"A": (nx, nx), "B": (nx, m), "C": (3, nx), "D": (3, m)}
    for k in "ABCD":
        if k not in arrays:
            arrays[k] = np.zeros(want[k])
        elif arrays[k].size == 0 and 0 in want[k]:
            arrays[k] = np.zeros(want[k])
        elif arrays[k].shape != want[k]:
            raise ScenarioError(
                source,
                f"{origin}.{k}" if origin == "controller" else origin,
                f"{k} is {arrays[k].shape[0]}x{arrays[k].shape[1]}; with {nx} states, {m} input "
                f"signals and 3 commands it must be {want[k][0]}x{want[k][1]}",
            )
    return arrays


def _system_file(path, source):
    """(matrices, dt or None, inputs or None, outputs or None) of a .toml or .npz system file."""
    key = "controller.system"
    if path.suffix == ".toml":
        try:
            return _system_values(
                read_toml(path, ScenarioError, missing="no such system file"), path
            )
        except ScenarioError as exc:
            raise ScenarioError(source, key, f"{path}: {exc.reason}") from None
    if path.suffix != ".npz":
        raise ScenarioError(source, key, f"{path.name}: a system file is .toml or .npz")
    data = _npz_values(path, source, key)
    try:
        return _system_values(data, path)
    except ScenarioError as exc:
        raise ScenarioError(source, key, f"{path}: {exc.reason}") from None


#: The largest system a controller may be: its states, inputs and outputs (each). A step is a
#: matrix-vector product per tick, so order n costs ~n² multiply-adds each 1/120 s and the ZOH
#: sampling an n×n matrix exponential; at 200 states that is 40,000 per tick, several times the
#: airframe's own frame. Controllers in this project have 0 to 10 states.
MAX_SYSTEM_ORDER = 200
#: The largest array of an .npz system file, uncompressed: a 200 × 200 float64 matrix is 320 kB,
#: so 4 MiB admits any system within MAX_SYSTEM_ORDER and refuses a zip bomb before it inflates.
MAX_NPZ_ARRAY_BYTES = 4 * 2**20


def _npz_values(path, source, key):
    """The arrays of an .npz system file as lists, each checked for size before it is read."""
    import os
    import stat
    import zipfile

    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise ScenarioError(source, key, f"no such system file {path}") from None
    except OSError as exc:
        raise ScenarioError(source, key, f"{path}: cannot be read: {exc.strerror}") from None
    if stat.S_ISDIR(mode):
        raise ScenarioError(source, key, f"{path}: is a directory, not a system file")
    if not stat.S_ISREG(mode):
        raise ScenarioError(source, key, f"{path}: {not_regular(mode)}")
    try:
        with zipfile.ZipFile(path) as archive:
            big = [i for i in archive.infolist() if i.file_size > MAX_NPZ_ARRAY_BYTES]
        if big:
            raise ScenarioError(
                source,
                key,
                f"{path}: array {big[0].filename!r} is {big[0].file_size} bytes uncompressed, over "
                f"the {MAX_NPZ_ARRAY_BYTES // 2**20} MiB limit (systems of at most "
                f"{MAX_SYSTEM_ORDER} states)",
            )
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k].tolist() for k in npz.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        # np.load takes a file that starts with the zip magic for an archive; BadZipFile is not an
        # OSError or ValueError.
        raise ScenarioError(source, key, f"{path}: not a readable .npz file ({exc})") from None


def _system_values(data, path):
    unknown = sorted(
        set(data) - {"A", "B", "C", "D", "dt_s", "time", "inputs", "outputs", "provenance"}
    )
    if unknown:
        raise ScenarioError(
            path, "", f"unknown key {unknown[0]!r} (known: A, B, C, D, time, dt_s, inputs, outputs)"
        )
    time = data.get("time", "discrete" if "dt_s" in data else "continuous")
    if time not in ("continuous", "discrete"):
        raise ScenarioError(path, "", f"time must be 'continuous' or 'discrete', not {time!r}")
    dt = data.get("dt_s")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float))):
        # true would otherwise be read as 1 s (bool is an int)
        what = "a boolean" if isinstance(dt, bool) else f"a {type(dt).__name__}"
        raise ScenarioError(path, "", f"dt_s must be a number of seconds, not {what} ({dt!r})")
    if time == "discrete" and not (
        isinstance(dt, (int, float)) and not isinstance(dt, bool) and math.isfinite(dt) and dt > 0
    ):
        raise ScenarioError(path, "", "a discrete system needs dt_s > 0 (its sampling period, s)")
    if time == "continuous" and dt is not None:
        raise ScenarioError(path, "", "dt_s is for time = 'discrete'")
    names = {}
    for k in ("inputs", "outputs"):
        v = data.get(k)
        if v is not None and not (isinstance(v, list) and all(isinstance(s, str) for s in v)):
            raise ScenarioError(path, "", f"{k} must be a list of signal names")
        names[k] = v
    mats = {k: data.get(k) for k in "ABCD"}
    return mats, (None if time == "continuous" else float(dt)), names["inputs"], names["outputs"]


#: The systems ``module:function`` factories returned in this process, by (folder, reference):
#: each factory is called once per process (at its scenario's first load), and the flights build
#: their controller from the system it returned (:func:`loaded_system`). A module is imported once
#: per process too, so a second call could only differ by the function's own state.
_SYSTEMS = {}


def loaded_system(ref, folder, source=""):
    """The system ``ref`` (``module:function``) returned when its scenario was loaded in this
    process; called now (and checked) in a process that never loaded it."""
    key = (str(folder), ref)
    if key not in _SYSTEMS:
        _system_function(ref, source, folder)
    return _SYSTEMS[key]


def _system_function(ref, source, folder):
    """(matrices, dt, nonlinear, inputs, outputs) of a ``module:function`` returning a control
    system, the function called once per process (:data:`_SYSTEMS`)."""
    import control

    key = "controller.system"
    cached = _SYSTEMS.get((str(folder), ref))
    if cached is None:
        fn = load_object(ref, folder, source, key)
        sys_ = call_at_load(fn, source, key, f"{ref}()")
    else:
        sys_ = cached
    if sys_ is True or not isinstance(sys_, control.NonlinearIOSystem):
        raise ScenarioError(
            source,
            key,
            f"{ref}() returned {type(sys_).__name__}, not a control.StateSpace "
            "or control.NonlinearIOSystem",
        )
    dt = sys_.dt
    if dt is True:
        raise ScenarioError(
            source, key, f"{ref}() is discrete with an unspecified dt (True); give its period"
        )
    dt = None if not dt else float(dt)
    _SYSTEMS[(str(folder), ref)] = sys_  # checked: what every later load and flight takes
    if isinstance(sys_, control.StateSpace):
        mats = {"A": sys_.A, "B": sys_.B, "C": sys_.C, "D": sys_.D}
        return mats, dt, None, None, None
    if max(sys_.nstates, sys_.ninputs, sys_.noutputs) > MAX_SYSTEM_ORDER:
        raise ScenarioError(
            source,
            key,
            f"{ref}() has {sys_.nstates} states, {sys_.ninputs} inputs, {sys_.noutputs} "
            f"outputs; at most {MAX_SYSTEM_ORDER} each",
        )
    return {}, dt, (ref, sys_.nstates, sys_.ninputs, sys_.noutputs), None, None


# ----------------------------------------------------------------------------------------------
# fmu


def _fmu_digest(path):
    """The FMU file's SHA-256, or None when it is no regular file this process can read: the
    assembly's check (:mod:`cosim.controllers.fmu_check`) then refuses it with its reason."""
    try:
        if not path.is_file():
            return None
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _fmu(table, source, folder, rate_hz):
    """The FMU kind's values and its file's hash; the FMU itself is checked by the assembly."""
    path = Path(table.fmu)
    path = path if path.is_absolute() else folder / path
    inputs = {var: sig for var, sig in table.inputs.items()}
    digest = _fmu_digest(path)
    return FmuSpec(
        signals=table.signals,
        fmu=table.fmu,
        fmu_path=str(path.resolve()),
        sha256=digest,
        inputs=tuple((var, _tuples(sig)) for var, sig in inputs.items()),
        outputs=tuple(table.outputs.items()),
        parameters=tuple((var, _tuples(v)) for var, v in table.parameters.items()),
        **_filter_fields(table),
    )
