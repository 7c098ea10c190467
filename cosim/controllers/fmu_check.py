"""Check a co-simulation FMU against a scenario's ``kind = "fmu"`` mapping before anything flies.

:func:`check_fmu_controller` reads the FMU's model description (FMPy) and refuses, as one
:class:`~cosim.infra.errors.ScenarioError` naming the scenario, the key and the FMU variable, every
mismatch it can see without running the FMU: a file that is not an FMU, an FMI version other than
2.0 and 3.0, an FMU without a co-simulation interface or without a binary for this machine, a fixed
communication step the controller period is not a multiple of, and, variable by variable, a missing
name, a wrong causality, variability or type, an array of the wrong size (FMI 3.0 dimensions, sized
by their structural parameters' start values or the values the scenario sets), an index out of
range, a scalar given a list or an array given a scalar. What it returns, an :class:`FmuPlan`, is
all :class:`cosim.controllers.fmu.FmuController` needs to step the FMU without looking again.

FMPy is imported inside the functions: loading a scenario of another kind does not pay for it.
"""

import difflib
import math
import os
import re
import stat
import xml.etree.ElementTree as ElementTree
import zipfile
from dataclasses import dataclass
from pathlib import Path

from cosim.config.names import COMMAND_NAMES
from cosim.infra.errors import ScenarioError
from cosim.infra.files import not_regular

#: FMU variable types an input or output may have, by FMI version (the controller's signals are
# reals).
REAL_TYPES = {"2.0": ("Real",), "3.0": ("Float64", "Float32")}

#: Integer parameter types and their ranges (FMI 2.0 Integer and Enumeration are 32-bit, FMI 3.0's
#: enumerations are Int64: FMI 3.0 standard, section 2.4.7.4).
_INT_RANGES = {
    "Integer": (-(2**31), 2**31 - 1),
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}
_FLOAT_TYPES = ("Real", "Float64", "Float32")
_FLOAT32_MAX = 3.4028234663852886e38

_INDEXED = re.compile(r"^(?P<name>[^\[\]]+?)\s*(?P<idx>(\[\s*\d+\s*(,\s*\d+\s*)*\])+)$")


@dataclass(frozen=True)
class FmuVariable:
    """One FMU variable the controller sets or reads.

    Attributes
    ----------
    name : str
        Its name in the model description.
    value_reference : int
    type : str
        The model description's type name: ``Real``, ``Integer``, ``Boolean``, ``Enumeration`` (FMI
        2.0) or ``Float64``, ``Float32``, ``Int8`` ... ``UInt64``, ``Boolean``, ``Enumeration``.
    shape : tuple of int
        ``()`` for a scalar; the array's dimensions (FMI 3.0), resolved for this scenario.
    causality : str
    """

    name: str
    value_reference: int
    type: str
    shape: tuple = ()
    causality: str = ""

    @property
    def size(self):
        """Number of values (1 for a scalar); an array is set and read row-major."""
        return math.prod(self.shape)


@dataclass(frozen=True)
class FmuPlan:
    """What the checked mapping asks of the FMU, for :class:`~cosim.controllers.fmu.FmuController`.

    Attributes
    ----------
    fmu_name : str
        The FMU's file name, for messages.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    model_name, model_identifier, instantiation_token : str
        From the model description (the co-simulation interface's model identifier; the GUID of
        FMI 2.0).
    rate_hz : int
        The controller rate the plan was checked for; the FMU is stepped by ``1 / rate_hz`` s.
    input_names : tuple of str
        The signals the FMU reads, flattened in the order of the inputs mapping (arrays row-major).
    inputs : tuple of FmuVariable
        The input variables, in mapping order; their values are ``input_names`` in that order.
    outputs : tuple of FmuVariable
        The distinct output variables read after each step (whole arrays).
    command_sources : tuple of (int, int)
        Per command (``COMMAND_NAMES`` order): the index into ``outputs`` and the row-major element.
    command_labels : tuple of str
        The mapped output per command as written in the scenario (``"y[0]"``), for messages.
    parameters : tuple of FmuVariable
        The variables the scenario sets, structural parameters first, then in mapping order.
    parameter_keys : tuple of str
        The scenario's name for each entry of ``parameters`` (the same names).
    fixed_step_s : float or None
        The FMU's fixed communication step (DefaultExperiment stepSize of an FMU that cannot vary
        its step); ``1 / rate_hz`` is a multiple of it. None when it can vary its step.
    """

    fmu_name: str
    fmi_version: str
    model_name: str
    model_identifier: str
    instantiation_token: str
    rate_hz: int
    input_names: tuple
    inputs: tuple
    outputs: tuple
    command_sources: tuple
    command_labels: tuple
    parameters: tuple
    parameter_keys: tuple
    fixed_step_s: float = None

    @property
    def parameter_by_name(self):
        """``{scenario name: FmuVariable}`` of the parameters."""
        return dict(zip(self.parameter_keys, self.parameters))


def check_fmu_controller(source, fmu_path, inputs, outputs, parameters, rate_hz):
    """Check an FMU and the scenario's mapping onto it; the plan the controller steps it by.

    Parameters
    ----------
    source : str
        The scenario file, for errors.
    fmu_path : Path
        The FMU file (already resolved against the scenario's folder).
    inputs : dict
        ``{FMU input variable: signal name}``, or a list of signal names (nested lists row-major for
        a multi-dimensional array) for an FMI 3.0 array variable.
    outputs : dict
        ``{command name: "var" | "var[i]"}`` (0-based; ``"var[i, j]"`` or ``"var[i][j]"`` for a
        multi-dimensional array). An FMI 2.0 variable literally named ``"y[1]"`` is taken by name.
    parameters : dict
        ``{FMU parameter: number | bool | nested lists (row-major arrays)}``; structural parameters
        (FMI 3.0) among them resize the arrays that depend on them.
    rate_hz : int
        Controller rate (Hz): the FMU is stepped by ``1 / rate_hz`` s.

    Returns
    -------
    FmuPlan

    Raises
    ------
    ScenarioError
        ``(source, key, reason)``, key ``controller.fmu``, ``controller.inputs.<var>``,
        ``controller.outputs.<command>`` or ``controller.parameters.<var>``; the reason names the
        FMU file or variable.
    """
    source = str(source)
    fmu_path = Path(fmu_path)
    fname = fmu_path.name

    def refuse(reason, key="controller.fmu"):
        raise ScenarioError(source, key, reason)

    names, version = _open_fmu(fmu_path, refuse)
    md = _read_model_description(fmu_path, refuse)
    cs = _co_simulation(fname, md, refuse)
    _check_binary(fname, names, version, cs.modelIdentifier, refuse)
    fixed_step_s = _check_step(fname, md, cs, rate_hz, refuse)
    fmu = _Described(source, fname, md, version)
    planned_parameters = _plan_parameters(fmu, parameters)
    planned_inputs, input_names = _plan_inputs(fmu, inputs)
    planned_outputs, sources, labels = _plan_outputs(fmu, outputs)
    return FmuPlan(
        fmu_name=fname,
        fmi_version=version,
        model_name=md.modelName or cs.modelIdentifier,
        model_identifier=cs.modelIdentifier,
        instantiation_token=md.guid or "",
        rate_hz=int(rate_hz),
        input_names=tuple(input_names),
        inputs=tuple(planned_inputs),
        outputs=tuple(planned_outputs),
        command_sources=tuple(sources),
        command_labels=tuple(labels),
        parameters=tuple(planned_parameters),
        parameter_keys=tuple(p.name for p in planned_parameters),
        fixed_step_s=fixed_step_s,
    )


class _Described:
    """An FMU's model description as the mapping checks read it: its variables by name and value
    reference, the structural parameters' values set so far, the real types of its FMI version."""

    def __init__(self, source, fname, md, version):
        self.source, self.fname, self.md, self.version = source, fname, md, version
        self.variables = {v.name: v for v in md.modelVariables}
        self.by_vr = {v.valueReference: v for v in md.modelVariables}
        self.structural = {}
        self.real_types = REAL_TYPES[version]
        self.type_words = "Real (FMI 2.0)" if version == "2.0" else "Float64 or Float32 (FMI 3.0)"

    def refuse(self, reason, key="controller.fmu"):
        raise ScenarioError(self.source, key, reason)

    def shape(self, var, key):
        return _shape(var, self.variables, self.by_vr, self.structural, key, self.refuse)

    def lookup(self, name, key, role):
        """The variable ``name``, or a refusal listing the FMU's variables of that ``role``."""
        md, fname = self.md, self.fname
        if not isinstance(name, str) or name not in self.variables:
            wanted = [v.name for v in md.modelVariables if v.causality in role]
            close = difflib.get_close_matches(str(name), wanted, n=3)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            listed = ", ".join(wanted[:12]) + (" ..." if len(wanted) > 12 else "")
            self.refuse(
                f"{fname} has no variable {name!r} (its {'/'.join(role)} variables: "
                f"{listed or 'none'}){hint}",
                key,
            )
        return self.variables[name]


def _co_simulation(fname, md, refuse):
    """The FMU's co-simulation interface, or its refusal naming what the FMU is instead."""
    cs = md.coSimulation
    if cs is None:
        has = [
            label
            for label, part in (
                ("model exchange", md.modelExchange),
                ("scheduled execution", md.scheduledExecution),
            )
            if part
        ]
        refuse(
            f"{fname} has no CoSimulation interface (it is {' and '.join(has) or 'neither'} only): "
            'kind = "fmu" flies co-simulation FMUs, which carry their own solver'
        )
    return cs


def _plan_parameters(fmu, parameters):
    """The scenario's parameters checked on the FMU, structural ones first (the sizes of the other
    variables depend on their values); their :class:`FmuVariable` in that order."""
    parameters = dict(parameters)
    ordered = sorted(
        parameters,
        key=lambda n: getattr(fmu.variables.get(n), "causality", "") != "structuralParameter",
    )
    planned_parameters = []
    for name in ordered:
        key = f"controller.parameters.{name}"
        var = fmu.lookup(name, key, ("parameter", "structuralParameter"))
        if var.causality not in ("parameter", "structuralParameter"):
            fmu.refuse(
                f"FMU variable {name!r} has causality {var.causality!r}, not parameter: "
                "only parameters can be set from the scenario",
                key,
            )
        if var.variability not in ("fixed", "tunable"):
            fmu.refuse(
                f"FMU parameter {name!r} has variability {var.variability!r}: only fixed and "
                "tunable parameters can be set",
                key,
            )
        shape = fmu.shape(var, key)
        _check_value(var, shape, parameters[name], fmu.version, key, fmu.refuse)
        if var.causality == "structuralParameter":
            fmu.structural[var.valueReference] = parameters[name]
        planned_parameters.append(
            FmuVariable(var.name, var.valueReference, var.type, shape, var.causality)
        )
    return planned_parameters


def _plan_inputs(fmu, inputs):
    """The scenario's inputs checked on the FMU: their :class:`FmuVariable` and the signal names
    they read, flattened row-major."""
    planned_inputs, input_names = [], []
    for name, signals in dict(inputs).items():
        key = f"controller.inputs.{name}"
        var = fmu.lookup(name, key, ("input",))
        if var.causality != "input":
            fmu.refuse(f"FMU variable {name!r} has causality {var.causality!r}, not input", key)
        if var.type not in fmu.real_types:
            fmu.refuse(
                f"FMU input {name!r} is {var.type}: an input fed by a signal must be "
                f"{fmu.type_words}",
                key,
            )
        shape = fmu.shape(var, key)
        if isinstance(signals, str):
            if shape:
                fmu.refuse(
                    f"FMU input {name!r} is an array of shape {_fmt_shape(shape)}: give a list of "
                    f"{math.prod(shape)} signal names, not one",
                    key,
                )
            flat = [signals]
        elif isinstance(signals, (list, tuple)):
            if not shape:
                fmu.refuse(f"FMU input {name!r} is a scalar: give one signal name, not a list", key)
            given = _nested_shape(signals)
            flat = _flatten(signals)
            if given is None or given != shape:
                got = (
                    "ragged rows"
                    if given is None
                    else f"{len(flat)} signals"
                    if len(shape) == len(given) == 1
                    else f"shape {_fmt_shape(given)}"
                )
                fmu.refuse(
                    f"FMU input {name!r} is an array of shape {_fmt_shape(shape)} "
                    f"({math.prod(shape)} values); the list gives {got}",
                    key,
                )
            if not all(isinstance(s, str) for s in flat):
                fmu.refuse(f"FMU input {name!r}: every entry must be a signal name", key)
        else:
            fmu.refuse(
                f"FMU input {name!r}: give a signal name or a list of them, not {signals!r}", key
            )
        planned_inputs.append(
            FmuVariable(var.name, var.valueReference, var.type, shape, var.causality)
        )
        input_names.extend(flat)

    return planned_inputs, input_names


def _plan_outputs(fmu, outputs):
    """Each command mapped to an FMU output (an element of an array output by its index): the
    outputs read, each command's ``(output, flat index)`` and the mapping as written."""
    outputs = dict(outputs)
    planned_outputs, sources, labels = [], [], []
    for command in COMMAND_NAMES:
        if command not in outputs:
            fmu.refuse(
                f"no FMU output is mapped to the command {command!r}",
                f"controller.outputs.{command}",
            )
    for command in COMMAND_NAMES:
        key = f"controller.outputs.{command}"
        spec = outputs[command]
        if not isinstance(spec, str):
            fmu.refuse(f'give the FMU output as a string, "y" or "y[0]", not {spec!r}', key)
        name, index = spec.strip(), None
        if name not in fmu.variables:
            match = _INDEXED.match(name)
            if match:
                name = match["name"]
                index = tuple(int(i) for i in re.findall(r"\d+", match["idx"]))
        var = fmu.lookup(name, key, ("output",))
        if var.causality != "output":
            fmu.refuse(f"FMU variable {name!r} has causality {var.causality!r}, not output", key)
        if var.type not in fmu.real_types:
            fmu.refuse(
                f"FMU output {name!r} is {var.type}: an output driving a command must be "
                f"{fmu.type_words}",
                key,
            )
        shape = fmu.shape(var, key)
        if index is None:
            if shape:
                fmu.refuse(
                    f"FMU output {name!r} is an array of shape {_fmt_shape(shape)}: name one "
                    "element, "
                    f'e.g. "{name}[0]"',
                    key,
                )
            flat_index = 0
        else:
            if not shape:
                fmu.refuse(
                    f'FMU output {name!r} is a scalar, not an array: name it "{name}" without an '
                    "index",
                    key,
                )
            if len(index) != len(shape):
                fmu.refuse(
                    f"FMU output {name!r} has {len(shape)} dimension(s) {_fmt_shape(shape)}: "
                    f"{spec!r} gives {len(index)} index(es)",
                    key,
                )
            for i, n in zip(index, shape):
                if not 0 <= i < n:
                    fmu.refuse(
                        f"index {i} is out of range for FMU output {name!r}, an array of shape "
                        f"{_fmt_shape(shape)} (0-based indices 0..{n - 1})",
                        key,
                    )
            flat_index = 0
            for i, n in zip(index, shape):
                flat_index = flat_index * n + i
        planned = FmuVariable(var.name, var.valueReference, var.type, shape, var.causality)
        if planned not in planned_outputs:
            planned_outputs.append(planned)
        sources.append((planned_outputs.index(planned), flat_index))
        labels.append(spec.strip())

    return planned_outputs, sources, labels


# ----------------------------------------------------------------------------------------------
# The file


def _open_fmu(path, refuse):
    """The FMU's ZIP member names and its FMI version (``"2.0"`` or ``"3.0"``); refuses the rest."""
    fname = path.name
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        refuse(f"no such FMU file: {path}")
    except OSError as exc:
        refuse(f"{path} cannot be read: {exc.strerror or exc}")
    if stat.S_ISDIR(mode):
        refuse(f"{path} is a directory, not an FMU file (zip an extracted FMU back into a .fmu)")
    if not stat.S_ISREG(mode):
        refuse(f"{path} {not_regular(mode)}")
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        refuse(f"{fname} is not an FMU: not a ZIP archive ({exc})")
    except OSError as exc:
        refuse(f"{fname} cannot be read: {exc.strerror or exc}")
    with archive:
        names = archive.namelist()
        if "modelDescription.xml" not in names:
            refuse(f"{fname} has no modelDescription.xml at the top of its archive: not an FMU")
        _check_members(fname, archive.infolist(), refuse)
        try:
            data = archive.read("modelDescription.xml")
        except (
            Exception
        ) as exc:  # a damaged archive: BadZipFile (CRC), zlib.error, EOFError, OSError
            refuse(
                f"{fname} cannot be read, its modelDescription.xml is damaged: "
                f"{type(exc).__name__}: {exc}"
            )
    try:
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as exc:
        refuse(f"{fname}: modelDescription.xml is not valid XML ({exc})")
    if root.tag != "fmiModelDescription":
        refuse(
            f"{fname}: modelDescription.xml is not an FMI model description (root element "
            f"<{root.tag}>)"
        )
    version = root.get("fmiVersion")
    if version == "2.0":
        return names, "2.0"
    if version is not None and (version == "3.0" or version.startswith("3.0.")):
        return names, "3.0"
    refuse(
        f"{fname} is an FMI {version} FMU: only FMI 2.0 and 3.0 co-simulation FMUs are supported"
    )


#: The most an FMU may inflate to when extracted (every member, uncompressed). The Reference FMUs
#: and pythonfmu's are under 1 MB and a large industrial FMU tens of MB; 512 MiB is far above both
#: and keeps a zip bomb (a 3 MB archive that inflates to GBs) from filling the temporary folder.
MAX_EXTRACTED_BYTES = 512 * 2**20
#: The largest modelDescription.xml read: FMPy parses it whole into memory (measured: an 834 kB
#: archive whose description inflates to ~1 GB took 1.9 GB before it was refused); 32 MiB holds
#: tens of thousands of variables.
MAX_MODEL_DESCRIPTION_BYTES = 32 * 2**20


def _check_members(fname, infos, refuse):
    """Refuse an archive whose member names would land outside the extraction folder (or that
    FMPy's extract refuses with a bare Exception: a backslash or a colon), or that inflates past
    the limits above, before anything is read or extracted."""
    for info in infos:
        name = info.filename
        parts = name.split("/")
        if "\\" in name or ":" in name or name.startswith("/") or ".." in parts:
            refuse(
                f"{fname}: archive member {name!r} is not a relative path inside the FMU "
                "(a backslash, colon, absolute path or '..'): not extracted"
            )
        if name == "modelDescription.xml" and info.file_size > MAX_MODEL_DESCRIPTION_BYTES:
            refuse(
                f"{fname}: modelDescription.xml is {info.file_size} bytes uncompressed, over the "
                f"{MAX_MODEL_DESCRIPTION_BYTES // 2**20} MiB limit"
            )
    total = sum(info.file_size for info in infos)
    if total > MAX_EXTRACTED_BYTES:
        refuse(
            f"{fname} inflates to {total} bytes, over the {MAX_EXTRACTED_BYTES // 2**20} MiB "
            "limit on an extracted FMU: not extracted"
        )


def _read_model_description(path, refuse):
    import fmpy

    try:
        return fmpy.read_model_description(str(path))
    except Exception as exc:  # FMPy raises its ValidationError, lxml's errors and bare Exceptions
        text = " ".join(str(exc).split())
        refuse(f"{path.name}: its modelDescription.xml cannot be read by FMPy: {text[:300]}")


def _check_binary(fname, names, version, model_identifier, refuse):
    import fmpy

    platform = fmpy.platform if version == "2.0" else fmpy.platform_tuple
    wanted = f"binaries/{platform}/{model_identifier}{fmpy.sharedLibraryExtension}"
    if wanted in names:
        return
    present = sorted(
        {
            n.split("/")[1]
            for n in names
            if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[2]
        }
    )
    has = (
        f"it has binaries for {', '.join(present)} only"
        if present
        else "it has no binaries at all"
        + (
            " (sources only: compile it for this platform first)"
            if any(n.startswith("sources/") for n in names)
            else ""
        )
    )
    refuse(f"{fname} has no binary for this machine's platform {platform} ({wanted}): {has}")


def _check_step(fname, md, cs, rate_hz, refuse):
    """The FMU's fixed communication step, when it declares one; refuses a period not a multiple."""
    if cs.canHandleVariableCommunicationStepSize:
        return None
    step = getattr(md.defaultExperiment, "stepSize", None)
    if step is None:
        return None
    step = float(step)
    if not (math.isfinite(step) and step > 0):
        refuse(
            f"{fname} declares a communication step of {step:g} s (DefaultExperiment stepSize) "
            "and cannot change it: a step must be a positive number of seconds"
        )
    period = 1.0 / rate_hz
    multiple = round(period / step)
    # A relative 1e-9: the period and the step are short decimals, read from text.
    if step <= 0 or multiple < 1 or abs(multiple * step - period) > 1e-9 * period:
        rates = [
            r
            for r in range(1, 10001)
            if abs(round(1 / (r * step)) * r * step - 1) < 1e-9 and round(1 / (r * step)) >= 1
        ]
        hint = f" (rates that are: {', '.join(map(str, rates[-4:][::-1]))} Hz)" if rates else ""
        refuse(
            f"{fname} cannot change its communication step (canHandleVariableCommunicationStepSize "
            f"= false) and declares a step of {step:g} s (DefaultExperiment stepSize): the "
            "controller "
            f"period 1/{rate_hz} s = {period:.6g} s is not a multiple of it{hint}"
        )
    return step


# ----------------------------------------------------------------------------------------------
# Variables


def _shape(var, variables, by_vr, structural, key, refuse):
    """A variable's dimensions: start values, or structural parameters (the scenario's value
    first)."""
    shape = []
    for dim in getattr(var, "dimensions", None) or ():
        if dim.start is not None:
            shape.append(int(dim.start))
            continue
        sizer = by_vr.get(dim.valueReference)
        if sizer is None:
            refuse(
                f"FMU variable {var.name!r} has a dimension given by value reference "
                f"{dim.valueReference}, which no variable has",
                key,
            )
        if dim.valueReference in structural:
            value = structural[dim.valueReference]
        else:
            try:
                value = int(str(sizer.start).split()[0])
            except (ValueError, IndexError):
                refuse(
                    f"FMU variable {var.name!r} is sized by {sizer.name!r}, which has no start "
                    f"value: set controller.parameters.{sizer.name}",
                    key,
                )
        shape.append(int(value))
    return tuple(shape)


def _fmt_shape(shape):
    return "(" + ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "") + ")"


def _nested_shape(value):
    """The shape of nested lists, or None when the rows are ragged."""
    if not isinstance(value, (list, tuple)):
        return ()
    if not value:
        return (0,)
    inner = [_nested_shape(v) for v in value]
    if any(s is None or s != inner[0] for s in inner):
        return None
    return (len(value),) + inner[0]


def _flatten(value):
    if isinstance(value, (list, tuple)):
        return [x for v in value for x in _flatten(v)]
    return [value]


def _check_value(var, shape, value, version, key, refuse):
    """A parameter's value: scalar or nested lists of ``shape``, each element of the right type."""
    name = var.name
    if isinstance(value, (list, tuple)):
        if not shape:
            refuse(
                f"FMU parameter {name!r} is a scalar ({var.type}): give one value, not a list", key
            )
        given = _nested_shape(value)
        if given != shape:
            refuse(
                f"FMU parameter {name!r} is an array of shape {_fmt_shape(shape)} "
                f"({math.prod(shape)} values, nested lists row-major); the value given has "
                + (f"shape {_fmt_shape(given)}" if given is not None else "ragged rows"),
                key,
            )
        elements = _flatten(value)
    else:
        if shape:
            refuse(
                f"FMU parameter {name!r} is an array of shape {_fmt_shape(shape)}: give nested "
                f"lists (row-major), not the single value {value!r}",
                key,
            )
        elements = [value]
    declared = getattr(var, "declaredType", None)
    low = _number(var.min if var.min is not None else getattr(declared, "min", None))
    high = _number(var.max if var.max is not None else getattr(declared, "max", None))
    items = None
    if var.type == "Enumeration" and declared is not None and getattr(declared, "items", None):
        items = {int(item.value): item.name for item in declared.items}
    for x in elements:
        if var.type in _FLOAT_TYPES:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                refuse(f"FMU parameter {name!r} is {var.type}: {x!r} is not a number", key)
            if not math.isfinite(x):
                refuse(f"FMU parameter {name!r}: {x!r} is not finite", key)
            if var.type == "Float32" and abs(x) > _FLOAT32_MAX:
                refuse(f"FMU parameter {name!r} is Float32: {x!r} is beyond its range", key)
        elif var.type in _INT_RANGES or var.type == "Enumeration":
            if isinstance(x, bool) or not isinstance(x, int):
                refuse(f"FMU parameter {name!r} is {var.type}: {x!r} is not an integer", key)
            lo, hi = _INT_RANGES[
                var.type
                if var.type != "Enumeration"
                else "Integer"
                if version == "2.0"
                else "Int64"
            ]
            if not lo <= x <= hi:
                refuse(
                    f"FMU parameter {name!r} is {var.type}: {x} is outside its range [{lo}, {hi}]",
                    key,
                )
            if items is not None and x not in items:
                refuse(
                    f"FMU parameter {name!r} is the enumeration {declared.name}: {x} is none of "
                    + ", ".join(f"{v} ({n})" for v, n in sorted(items.items())),
                    key,
                )
        elif var.type == "Boolean":
            if not isinstance(x, bool):
                refuse(f"FMU parameter {name!r} is Boolean: give true or false, not {x!r}", key)
        else:
            refuse(
                f"FMU parameter {name!r} is {var.type}: only numbers and booleans can be set "
                "from the scenario",
                key,
            )
        if low is not None and not isinstance(x, bool) and x < low:
            refuse(f"FMU parameter {name!r}: {x!r} is below its min {low:g}", key)
        if high is not None and not isinstance(x, bool) and x > high:
            refuse(f"FMU parameter {name!r}: {x!r} is above its max {high:g}", key)


def _number(text):
    if text is None:
        return None
    try:
        return float(text)
    except (TypeError, ValueError):
        return None
