"""An FMI 2.0 or 3.0 co-simulation FMU flown as the controller (``kind = "fmu"``), through FMPy.

The FMU is checked and mapped first (:func:`cosim.controllers.fmu_check.check_fmu_controller`, which
returns the :class:`~cosim.controllers.fmu_check.FmuPlan` used here). An :class:`FmuController`
extracts the FMU once into a temporary folder; each flight (:meth:`FmuController.new_context`)
instantiates it, sets the scenario's parameters, initializes it with the first inputs and then steps
it once per controller period: set inputs, ``doStep(t, 1 / rate_hz)``, get outputs (FMI's
co-simulation cycle).

Every instance is freed exactly once: by :meth:`FmuContext.close`, or when its context is
garbage-collected unclosed (an instance that returned ``fmi*Fatal`` is abandoned instead: the
standard allows no further call to it). The extracted folder goes when the controller is closed,
or collected once no context needs it (``weakref.finalize``, which also runs at interpreter exit).

The per-step path calls the FMU's C functions directly (ctypes function pointers FMPy loaded, value
references and value buffers prepared once); the setup calls go through FMPy's wrappers.
"""

import collections
import ctypes
import itertools
import os
import re
import shutil
import sys
import tempfile
import weakref
from math import isfinite
from pathlib import Path

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave

from cosim.infra.errors import ControllerFailure

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: The C type of the inputs' and outputs' values (fmi2Real, fmi3Float64, fmi3Float32).
_CTYPES = {"Real": ctypes.c_double, "Float64": ctypes.c_double, "Float32": ctypes.c_float}
_FMI2_SETTER = {
    "Real": "setReal",
    "Integer": "setInteger",
    "Enumeration": "setInteger",
    "Boolean": "setBoolean",
}


class FmuController:
    """A co-simulation FMU as the controller, stepped once per controller period.

    Timing: ``context.step(t, inputs)`` sets the inputs sampled at ``t``, asks the FMU for one
    communication step ``doStep(t, 1 / rate_hz)`` and returns the FMU's outputs at the end of it;
    the loop holds those commands over ``[t, t + 1 / rate_hz)``. A sampled law that computes its
    output inside its step (``u_k = f(x_k, y_k)``) therefore gives ``u_k`` with no delay; a
    continuous-time FMU (an integrator inside ``doStep``) gives ``y(t + dt)``, its state one
    period ahead of the inputs held over the step.

    Parameters
    ----------
    fmu_path : Path
        The FMU file the plan was checked against.
    plan : FmuPlan
        From :func:`cosim.controllers.fmu_check.check_fmu_controller`.
    rate_hz : int
        Controller rate (Hz); must be the rate the plan was checked for.
    parameters : dict
        ``{FMU parameter: value}``, the mapping the plan was checked with (nested lists row-major);
        set on every new instance before initialization (structural parameters in FMI 3.0's
        Configuration Mode).

    Attributes
    ----------
    rate_hz : int
    input_names : tuple of str
        The signals it reads, flattened in the order of the inputs mapping.
    diagnostic_names : tuple
        Empty: the commands are the FMU's only recorded outputs.
    """

    def __init__(self, fmu_path, plan, rate_hz, parameters):
        if int(rate_hz) != plan.rate_hz:
            raise ValueError(
                f"the plan for {plan.fmu_name} was checked at {plan.rate_hz} Hz, not {rate_hz} Hz"
            )
        self.plan = plan
        self.rate_hz = int(rate_hz)
        self.input_names = tuple(plan.input_names)
        self.diagnostic_names = ()
        self._parameters = _flat_parameters(plan, parameters)
        self._folder = _ExtractedFmu(Path(fmu_path))
        self._contexts = weakref.WeakSet()
        self._count = itertools.count()

    def new_context(self, inputs0):
        """A fresh instance, initialized with the first inputs (``input_names`` order).

        Raises
        ------
        ControllerFailure
            When the FMU cannot be loaded, instantiated or initialized (its message and log).
        """
        if not self._folder.alive:
            raise RuntimeError(f"the controller for {self.plan.fmu_name} is closed")
        inputs0 = [float(x) for x in inputs0]
        if len(inputs0) != len(self.input_names):
            raise ValueError(
                f"{len(inputs0)} initial inputs for the {len(self.input_names)} inputs "
                f"{self.input_names}"
            )
        context = FmuContext(self, inputs0, f"{self.plan.model_identifier}_{next(self._count)}")
        self._contexts.add(context)
        return context

    def close(self):
        """Free every open instance and remove the extracted FMU (idempotent)."""
        for context in list(self._contexts):
            context.close()
        self._folder.remove()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class FmuContext:
    """One flight's FMU instance (see :class:`FmuController` for the timing)."""

    def __init__(self, controller, inputs0, instance_name):
        plan = controller.plan
        self._name = plan.fmu_name
        self._dt = 1.0 / controller.rate_hz
        self._instance = _Instance(plan, controller._folder, instance_name)
        # Frees the instance if this context is dropped unclosed; holds no reference to the context.
        self._finalizer = weakref.finalize(self, self._instance.free)
        try:
            self._instance.start(controller._parameters, inputs0)
        except ControllerFailure:
            self.close()
            raise
        except Exception as exc:  # FMPy raises bare Exceptions (library load, instantiation)
            if getattr(exc, "status", None) == 4:  # an FMICallException with fmi*Fatal
                self._instance.state = "fatal"
            self.close()
            raise ControllerFailure(
                f"FMU {self._name}: {_describe(exc, self._instance.messages)} "
                "during initialization (t = 0 s)"
            ) from exc
        self._prepare(plan)

    def _prepare(self, plan):
        """Buffers, value references and the C functions of the per-step path, made once."""
        fmi3 = plan.fmi_version == "3.0"
        dll, component = self._instance.slave.dll, self._instance.slave.component
        self._component = component
        # Inputs: one set call per type, the values gathered from the inputs vector by position.
        groups, position = {}, 0
        for var in plan.inputs:
            vrs, positions = groups.setdefault(var.type, ([], []))
            vrs.append(var.value_reference)
            positions.extend(range(position, position + var.size))
            position += var.size
        self._inputs = []
        for type_name, (vrs, positions) in groups.items():
            buf = (_CTYPES[type_name] * len(positions))()
            args = (component, (ctypes.c_uint * len(vrs))(*vrs), len(vrs), buf) + (
                (len(positions),) if fmi3 else ()
            )
            whole = len(groups) == 1 and positions == list(range(len(positions)))
            self._inputs.append(
                (
                    buf,
                    None if whole else tuple(positions),
                    getattr(dll, f"fmi3Set{type_name}" if fmi3 else "fmi2SetReal"),
                    args,
                )
            )
        # Outputs: whole variables read per type; the commands picked from the buffers.
        self._outputs, picks = [], {}
        for type_name in dict.fromkeys(v.type for v in plan.outputs):
            members = [(i, v) for i, v in enumerate(plan.outputs) if v.type == type_name]
            n = sum(v.size for _, v in members)
            buf = (_CTYPES[type_name] * n)()
            offset = 0
            for i, v in members:
                picks[i] = (buf, offset)
                offset += v.size
            vrs = (ctypes.c_uint * len(members))(*(v.value_reference for _, v in members))
            args = (component, vrs, len(members), buf) + ((n,) if fmi3 else ())
            self._outputs.append(
                (getattr(dll, f"fmi3Get{type_name}" if fmi3 else "fmi2GetReal"), args)
            )
        (self._b0, self._i0), (self._b1, self._i1), (self._b2, self._i2) = (
            (picks[i][0], picks[i][1] + element) for i, element in plan.command_sources
        )
        self._labels = plan.command_labels
        self._fmi3 = fmi3
        self._do_step = dll.fmi3DoStep if fmi3 else dll.fmi2DoStep
        self._terminate = ctypes.c_bool()
        # fmi3DoStep(noSetFMUStatePriorToCurrentPoint, eventHandlingNeeded, terminateSimulation,
        # earlyReturn, lastSuccessfulTime); fmi2DoStep(noSetFMUStatePriorToCurrentPoint).
        self._step_tail = (
            (True, ctypes.c_bool(), self._terminate, ctypes.c_bool(), ctypes.c_double())
            if fmi3
            else (1,)
        )

    def step(self, t_s, inputs):
        """Inputs at ``t_s`` (``input_names`` order) -> the 3 commands (``COMMAND_NAMES`` order)
        held over ``[t_s, t_s + 1 / rate_hz)``: the FMU's outputs after its step from ``t_s``.

        Raises
        ------
        ControllerFailure
            The FMU returned an error status (its message and log), asked to end the simulation, or
            gave a non-finite command.
        """
        if self._instance.state != "running":
            self._refuse_dead(t_s)
        for buf, positions, fn, args in self._inputs:
            if positions is None:
                buf[:] = inputs
            else:
                for j, p in enumerate(positions):
                    buf[j] = inputs[p]
            status = fn(*args)
            if status > 1:
                self._fail(t_s, fn.__name__, status)
        status = self._do_step(self._component, t_s, self._dt, *self._step_tail)
        if status > 1:
            self._fail(t_s, self._do_step.__name__, status)
        if self._terminate.value:  # FMI 3.0: the FMU asks to end the simulation
            self._instance.state = "stopped"
            raise ControllerFailure(
                f"FMU {self._name}: asked to end the simulation (fmi3DoStep "
                f"terminateSimulation){_log_tail(self._instance.messages)} at t = {t_s:.6g} s"
            )
        for fn, args in self._outputs:
            status = fn(*args)
            if status > 1:
                self._fail(t_s, fn.__name__, status)
        u = [self._b0[self._i0], self._b1[self._i1], self._b2[self._i2]]
        if not (isfinite(u[0]) and isfinite(u[1]) and isfinite(u[2])):
            bad = ", ".join(
                f"{label} = {value!r}"
                for label, value in zip(self._labels, u)
                if not isfinite(value)
            )
            self._instance.state = "stopped"
            raise ControllerFailure(f"FMU {self._name}: non-finite output {bad} at t = {t_s:.6g} s")
        return u

    def _fail(self, t_s, function, status):
        inst = self._instance
        inst.state = "fatal" if status == 4 else "error" if status == 3 else "stopped"
        raise ControllerFailure(
            f"FMU {self._name}: {function} returned {_STATUS[status] if status < 6 else status}"
            f"{_log_tail(inst.messages)} at t = {t_s:.6g} s"
        )

    def _refuse_dead(self, t_s):
        raise ControllerFailure(
            f"FMU {self._name}: stepped at t = {t_s:.6g} s after it "
            + ("was closed" if self._instance.state == "closed" else "failed")
        )

    def close(self):
        """Terminate and free the instance, once; safe after a failure (see
        :meth:`_Instance.free`)."""
        self._finalizer()


class _Instance:
    """The FMPy slave of one context and its life cycle; the finalizer's target (no context ref).

    ``state``: ``"new"`` (not instantiated), ``"instantiated"``, ``"running"`` (initialized),
    ``"stopped"`` (a discard, a termination request or a non-finite output: terminate is still
    allowed), ``"error"`` (only freeInstance is allowed), ``"fatal"`` (no call is allowed: FMI 2.0
    and 3.0 standards, section 2.1.3 / 2.2.3 on fmi*Fatal) or ``"closed"``.
    """

    def __init__(self, plan, folder, instance_name):
        self.plan = plan
        self.folder = folder  # the extracted files outlive every instance loaded from them
        self.instance_name = instance_name
        self.messages = collections.deque(maxlen=8)
        self.state = "new"
        self.slave = None
        self._env = None
        self._path_entries = []

    def start(self, parameters, inputs0):
        plan = self.plan
        kwargs = dict(
            guid=plan.instantiation_token,
            unzipDirectory=str(self.folder.path),
            modelIdentifier=plan.model_identifier,
            instanceName=self.instance_name,
        )
        cwd = os.getcwd()
        try:  # FMPy changes into the binary's folder to load it and does not change back on failure
            self.slave = (FMU2Slave if plan.fmi_version == "2.0" else FMU3Slave)(**kwargs)
        finally:
            os.chdir(cwd)
        before = self._entries_inside()
        try:
            if plan.fmi_version == "2.0":
                self._start2(parameters, inputs0)
            else:
                self._start3(parameters, inputs0)
        finally:
            added = self._entries_inside()
            for entry in before:
                if entry in added:
                    added.remove(entry)
            self._path_entries = added
        self.state = "running"

    def _entries_inside(self):
        inside = str(self.folder.path)
        return [p for p in sys.path if isinstance(p, str) and p.startswith(inside)]

    def _start2(self, parameters, inputs0):
        slave = self.slave
        self._env = _Fmi2Log.register(self.messages)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _Fmi2Log.logger
        callbacks.allocateMemory = fmpy.fmi2.defaultCallbacks.allocateMemory
        callbacks.freeMemory = fmpy.fmi2.defaultCallbacks.freeMemory
        callbacks.componentEnvironment = self._env
        _Fmi2Log.add_proxy(callbacks)
        slave.instantiate(callbacks=callbacks, loggingOn=True)
        self.state = "instantiated"
        slave.setupExperiment(startTime=0.0)
        for var, values in parameters:  # FMI 2.0 variables are scalars: one value each
            getattr(slave, _FMI2_SETTER[var.type])([var.value_reference], values)
        slave.enterInitializationMode()
        self._set_inputs0(inputs0, lambda vrs, values, type_name: slave.setReal(vrs, values))
        slave.exitInitializationMode()

    def _start3(self, parameters, inputs0):
        slave, messages = self.slave, self.messages

        def log(env, status, category, message):
            messages.append((status, (message or b"").decode("utf-8", "replace")))

        slave.instantiate(loggingOn=True, logMessage=log)
        self.state = "instantiated"
        structural = [(v, x) for v, x in parameters if v.causality == "structuralParameter"]
        if structural:
            slave.enterConfigurationMode()
            for var, values in structural:
                _set3(slave, var, values)
            slave.exitConfigurationMode()
        for var, values in parameters:
            if var.causality != "structuralParameter":
                _set3(slave, var, values)
        slave.enterInitializationMode(startTime=0.0)
        self._set_inputs0(
            inputs0, lambda vrs, values, type_name: getattr(slave, "set" + type_name)(vrs, values)
        )
        slave.exitInitializationMode()

    def _set_inputs0(self, inputs0, setter):
        position = 0
        for var in self.plan.inputs:
            setter([var.value_reference], inputs0[position : position + var.size], var.type)
            position += var.size

    def free(self):
        """Terminate (when allowed) and free the instance; a no-op after the first call."""
        state, self.state = self.state, "closed"
        slave = self.slave
        try:
            if slave is None or state in ("closed", "fatal"):
                return
            if state == "new":  # loaded, never instantiated
                slave.freeLibrary()
                return
            if state in ("running", "stopped"):
                try:
                    slave.terminate()
                except Exception:  # a failing terminate must not keep the instance from being freed
                    pass
            try:
                slave.freeInstance()  # fmi*FreeInstance, then unloads the library
            except Exception:
                pass
        finally:
            self.slave = None
            if self._env is not None:
                _Fmi2Log.unregister(self._env)
                self._env = None
            # An FMU that embeds Python (pythonfmu) puts its resources folder on this process's
            # sys.path at every instantiation and leaves it there: a campaign's worker would gather
            # one entry per flight. The instance is gone, so the entries it added go too.
            for entry in self._path_entries:
                if entry in sys.path:
                    sys.path.remove(entry)
            self._path_entries = []


def _set3(slave, var, values):
    setter = "setInt64" if var.type == "Enumeration" else "set" + var.type
    getattr(slave, setter)([var.value_reference], values)


def _flat_parameters(plan, parameters):
    """``[(FmuVariable, flat values)]`` in the plan's order, converted to the variable's type."""
    specs = plan.parameter_by_name
    if set(parameters) != set(specs):
        raise ValueError(
            f"parameters {sorted(parameters)} are not the ones the plan was checked with: "
            f"{sorted(specs)}"
        )
    out = []
    for name, var in zip(plan.parameter_keys, plan.parameters):
        flat = _flatten(parameters[name])
        if len(flat) != var.size:
            raise ValueError(f"parameter {name!r}: {len(flat)} values for shape {var.shape}")
        cast = (
            float
            if var.type in ("Real", "Float64", "Float32")
            else bool
            if var.type == "Boolean"
            else int
        )
        out.append((var, [cast(x) for x in flat]))
    return out


def _flatten(value):
    if isinstance(value, (list, tuple)):
        return [x for v in value for x in _flatten(v)]
    return [value]


def _log_tail(messages):
    """The FMU's last (up to 3) log messages of the worst status logged, as ``" (FMU log:
    ...)"``."""
    if not messages:
        return ""
    worst = max(status for status, _ in messages)
    picked = [
        " ".join(text.split()) for status, text in messages if status == worst and text.strip()
    ][-3:]
    return f" (FMU log: {' | '.join(picked)[:500]})" if picked else ""


def _describe(exc, messages):
    if isinstance(exc, FMICallException):
        label = _STATUS[exc.status] if 0 <= exc.status < 6 else exc.status
        return f"{exc.function} returned {label}{_log_tail(messages)}"
    return f"{' '.join(str(exc).split())[:300]}{_log_tail(messages)}"


class _Fmi2Log:
    """The FMI 2.0 logger callback, one for the process.

    FMI 2.0's logger is variadic (printf-style); FMPy's native proxy formats the message and calls
    one Python function, kept in a single global of its library, so this one function serves every
    instance, told apart by the ``componentEnvironment`` each was instantiated with. (Whoever calls
    the proxy last in the process owns that global: FMU 2.0 instances FMPy makes with its default
    callbacks then print through here, as FMPy would.)
    """

    _queues = {}
    _ids = itertools.count(1)

    @staticmethod
    def _log(env, instance_name, status, category, message):
        queue = _Fmi2Log._queues.get(env)
        text = (message or b"").decode("utf-8", "replace")
        if queue is not None:
            queue.append((status, text))
        else:  # an instance someone else made through FMPy's default callbacks: print as FMPy does
            print(f"[{_STATUS[status] if 0 <= status < 6 else status}] {text}")

    logger = fmi2CallbackLoggerTYPE(_log)

    @classmethod
    def register(cls, queue):
        env = next(cls._ids)
        cls._queues[env] = queue
        return env

    @classmethod
    def unregister(cls, env):
        cls._queues.pop(env, None)

    @staticmethod
    def add_proxy(callbacks):
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(callbacks))


def _extraction_prefix(pid=None):
    """``cosim_fmu_<host>-<pid>_``: an extraction folder names the process that owns it."""
    from cosim.infra.outputs import _host_tag

    return f"cosim_fmu_{_host_tag()}-{os.getpid() if pid is None else pid}_"


_EXTRACTION_RE = re.compile(r"^cosim_fmu_(?P<host>[A-Za-z0-9_-]+)-(?P<pid>\d+)_[A-Za-z0-9_]+$")


def sweep_dead_extractions(folder=None):
    """Remove the FMU extraction folders in ``folder`` (default: the temporary directory) whose
    owner process (on this host) is dead: a run ended by SIGKILL, a segfault or ``os._exit``
    cannot remove its own, so the next FMU run does. Returns the names removed."""
    from cosim.infra.outputs import _writer_dead

    folder = Path(folder or tempfile.gettempdir())
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _EXTRACTION_RE.match(entry.name)
        if m is None or not entry.is_dir(follow_symlinks=False):
            continue
        if _writer_dead(m["host"], int(m["pid"])):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(entry.name)
    return removed


class _ExtractedFmu:
    """The FMU extracted into a temporary folder, removed by :meth:`remove` or on collection."""

    def __init__(self, fmu_path):
        sweep_dead_extractions()
        self.path = Path(tempfile.mkdtemp(prefix=_extraction_prefix()))
        self._finalizer = weakref.finalize(self, shutil.rmtree, str(self.path), ignore_errors=True)
        try:
            fmpy.extract(str(fmu_path), str(self.path))
        except Exception:
            self.remove()
            raise

    @property
    def alive(self):
        return self._finalizer.alive

    def remove(self):
        self._finalizer()
