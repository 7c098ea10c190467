"""Build the FMUs the FMU-controller tests fly, inside the test's own folder.

FMI 2.0 FMUs are built with pythonfmu, FMI 3.0 ones (array variables, a structural parameter, a
model-exchange-only one) with pythonfmu3: real FMUs with the real FMI binaries those packages ship,
loaded by FMPy like any other. Their Python slaves run in the test's own interpreter, so a slave's
module-level ``EVENTS`` list shows what the FMI calls did (``terminate``, the instance freed).

One FMI 3.0 FMU is written in C and compiled with gcc against the FMI 3.0 headers FMPy ships
(pythonfmu3 has no Float32 variables): Float32 and Float64 variables and a genuine fmi3Error from C.

A few refusals need an FMU no exporter writes on purpose; they are made from a built FMU by
rewriting its archive, and say so: a Windows-only copy (its Linux binary left out) and an FMI 1.0
model description.
"""

import importlib
import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

#: The gain FMU's gain k (its start value) and the test tolerance it implies: outputs are products
#: of doubles, exact to rounding.
GAIN_K = 2.5

_GAIN2 = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Variability, Fmi2Slave, Real, Integer, Boolean, DefaultExperiment
from pythonfmu.enums import Fmi2Status

EVENTS = []


class {cls}(Fmi2Slave):
    """y_gain = k * u_a + offset; y_sum = Euler integral of u_b (x += u_b * dt in the step);
    y_time = the communication point the step started from. Fails (logs an error, refuses the step:
    fmi2Discard) from t >= fail_at, in
    its initialization when fail_at < 0; gives NaN from t >= nan_at."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = {k!r}
        self.offset = 0.0
        self.fail_at = 1e9
        self.nan_at = 1e9
        self.count = 0
        self.enabled = True
        self.u_a = 0.0
        self.u_b = 0.0
        self.u_c = 0.0
        self.i_in = 0
        self.y_gain = 0.0
        self.y_sum = 0.0
        self.y_time = -1.0
        self.i_out = 0
        self.x_state = 0.0
        self.k2 = 0.0
        EVENTS.append("instantiate")
{default_experiment}
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("offset", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("nan_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("count", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Boolean("enabled", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("k2", causality=Fmi2Causality.calculatedParameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u_a", causality=Fmi2Causality.input))
        self.register_variable(Real("u_b", causality=Fmi2Causality.input))
        self.register_variable(Real("u_c", causality=Fmi2Causality.input))
        self.register_variable(Integer("i_in", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("y_gain", causality=Fmi2Causality.output))
        self.register_variable(Real("y_sum", causality=Fmi2Causality.output))
        self.register_variable(Real("y_time", causality=Fmi2Causality.output))
        self.register_variable(Integer("i_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Real("x_state", causality=Fmi2Causality.local))
        # FMI 2.0 has no arrays: exporters flatten them into scalars named like this one.
        self.register_variable(Real("yv[1]", causality=Fmi2Causality.output, getter=lambda: 10.0 * self.y_gain))

    def exit_initialization_mode(self):
        EVENTS.append(("init", self.k, self.offset, self.count, self.enabled, self.u_a, self.u_b))
        if self.fail_at < 0:
            raise RuntimeError("refuses to initialize: fail_at < 0")

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at:
            # Logged as an error and refused (pythonfmu returns fmi2Discard): raising would make it
            # fmi2Fatal, after which no FMI call may free the instance, and pythonfmu's library then
            # corrupts the heap at interpreter exit now and then (seen: abort in 1 of 8 test runs).
            self.log(f"commanded failure at t = {{current_time:g}}", Fmi2Status.error)
            return False
        self.x_state += self.u_b * step_size
        self.y_gain = self.k * self.u_a + self.offset
        self.y_sum = self.x_state
        self.y_time = current_time
        if current_time >= self.nan_at:
            self.y_gain = math.nan
        return True

    def terminate(self):
        EVENTS.append("terminate")

    def __del__(self):
        EVENTS.append("freed")
'''

_SPACE3 = '''
import numpy as np
from pythonfmu3 import (Fmi3Causality, Fmi3Variability, Fmi3Slave, Fmi3Status, Fmi3StepResult, Float64, Int32,
                        UInt64, Boolean, Dimension)

EVENTS = []


class {cls}(Fmi3Slave):
    """y = K u + w (K is 3 x m, u has m entries, m a structural parameter, start 3); z = sum(u);
    Y2 = [[y0, y1], [y2, w]] (a 2 x 2 output). From t >= fail_at it logs and returns fmi3Error
    (raising would be fmi3Fatal), from t >= error_at it logs and returns fmi3Error, from t >= stop_at it asks to end
    the simulation (terminateSimulation)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.m = 3
        self.K = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])
        self.u = np.zeros(3)
        self.w = 0.0
        self.y = np.zeros(3)
        self.z = 0.0
        self.Y2 = np.zeros((2, 2))
        self.count_in = 0
        self.flag = False
        self.fail_at = 1e9
        self.error_at = 1e9
        self.stop_at = 1e9
        EVENTS.append("instantiate")

        def setter(name):
            return lambda v: setattr(self, name, np.reshape(np.asarray(v, dtype=float), np.shape(getattr(self, name))))

        def resize_m(v):
            self.m = int(v)
            self.u = np.zeros(self.m)
            self.K = np.zeros((3, self.m))

        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous))
        self.register_variable(UInt64("m", start=3, causality=Fmi3Causality.structuralParameter,
                                      variability=Fmi3Variability.fixed, setter=resize_m))
        self.register_variable(Float64("K", causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable,
                                       dimensions=[Dimension(start="3"), Dimension(valueReference="1")],
                                       setter=setter("K")))
        self.register_variable(Float64("fail_at", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed))
        self.register_variable(Float64("error_at", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed))
        self.register_variable(Float64("stop_at", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed))
        self.register_variable(Boolean("flag", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed))
        self.register_variable(Float64("u", causality=Fmi3Causality.input, variability=Fmi3Variability.continuous,
                                       dimensions=[Dimension(valueReference="1")], setter=setter("u")))
        self.register_variable(Float64("w", causality=Fmi3Causality.input, variability=Fmi3Variability.continuous))
        self.register_variable(Int32("count_in", causality=Fmi3Causality.input, variability=Fmi3Variability.discrete))
        self.register_variable(Float64("y", causality=Fmi3Causality.output, variability=Fmi3Variability.continuous,
                                       dimensions=[Dimension(start="3")]))
        self.register_variable(Float64("z", causality=Fmi3Causality.output, variability=Fmi3Variability.continuous))
        self.register_variable(Float64("Y2", causality=Fmi3Causality.output, variability=Fmi3Variability.continuous,
                                       dimensions=[Dimension(start="2"), Dimension(start="2")]))

    def exit_initialization_mode(self):
        EVENTS.append(("init", self.m, self.K.tolist(), self.u.tolist(), self.flag))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at:
            # Logged and fmi3Error, not raised: see the FMI 2.0 gain's fail_at (Fatal leaks at exit).
            self.log(f"commanded failure at t = {{current_time:g}}", Fmi3Status.error)
            return Fmi3StepResult(status=Fmi3Status.error)
        if current_time >= self.error_at:
            self.log(f"commanded error status at t = {{current_time:g}}", Fmi3Status.error)
            return Fmi3StepResult(status=Fmi3Status.error)
        if current_time >= self.stop_at:
            return Fmi3StepResult(terminateSimulation=True)
        self.y = self.K @ self.u + self.w
        self.z = float(np.sum(self.u))
        self.Y2 = np.array([[self.y[0], self.y[1]], [self.y[2], self.w]])
        return True

    def terminate(self):
        EVENTS.append("terminate")

    def __del__(self):
        EVENTS.append("freed")
'''

_ME3 = '''
from pythonfmu3 import Fmi3Causality, Fmi3Variability, Fmi3SlaveBase, ModelExchange, Float64, Fmi3Initial


class {cls}(Fmi3SlaveBase, ModelExchange):
    """dx/dt = -k x, model exchange only: no CoSimulation element, no solver of its own."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.k = 1.0
        self.x = 1.0
        self.derx = 0.0
        self.u = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous))
        self.register_variable(Float64("x", causality=Fmi3Causality.output, start=1, variability=Fmi3Variability.continuous,
                                       initial=Fmi3Initial.exact))
        self.register_variable(Float64("derx", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous, derivative=1))
        self.register_variable(Float64("k", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed))
        self.register_variable(Float64("u", causality=Fmi3Causality.input, variability=Fmi3Variability.continuous))

    def get_continuous_state_derivatives(self):
        self.derx = -self.k * self.x + self.u
        return [self.derx]
'''

_FMI1_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="1.0" modelName="{name}" modelIdentifier="{name}"
  guid="{{8c4e810f-3df3-4a00-8276-176fa3c9f000}}" numberOfContinuousStates="0" numberOfEventIndicators="0">
  <ModelVariables>
    <ScalarVariable name="u_a" valueReference="0" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y_gain" valueReference="1" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <Implementation><CoSimulation_StandAlone><Capabilities/></CoSimulation_StandAlone></Implementation>
</fmiModelDescription>
"""


def _build(builder, source, folder, module, **options):
    """Write ``source`` as ``module.py`` in ``folder`` and build it; the FMU's path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    script = folder / f"{module}.py"
    script.write_text(textwrap.dedent(source), encoding="utf-8")
    saved = list(sys.path)
    try:  # the builders import the script to read its variables, from its folder on sys.path
        fmu = builder.build_FMU(script, dest=folder, **options)
    finally:
        sys.path[:] = saved
    return Path(fmu)


def slave_module(module):
    """The slave's module, as the FMU's embedded interpreter (this one) imported it."""
    return sys.modules.get(module) or importlib.import_module(module)


def build_gain2(folder, module="cosim_gain2", *, fixed_step_s=None):
    """The FMI 2.0 gain FMU (pythonfmu); ``fixed_step_s`` makes it a fixed-step FMU
    (canHandleVariableCommunicationStepSize = false, DefaultExperiment stepSize)."""
    from pythonfmu import FmuBuilder

    experiment = (
        ""
        if fixed_step_s is None
        else (
            "        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, "
            f"step_size={fixed_step_s!r})"
        )
    )
    source = _GAIN2.format(
        cls=module.title().replace("_", ""), k=GAIN_K, default_experiment=experiment
    )
    options = {} if fixed_step_s is None else {"canHandleVariableCommunicationStepSize": False}
    return _build(FmuBuilder, source, folder, module, **options)


def build_space3(folder, module="cosim_space3"):
    """The FMI 3.0 array FMU (pythonfmu3): u[m], K[3][m], m structural (start 3), y[3], Y2[2][2]."""
    from pythonfmu3 import FmuBuilder

    # pythonfmu3 0.3.4 writes canHandleVariableCommunicationStepSize from an unrelated option's
    # value (false) unless it is given: say what the slave does, which is any step.
    return _build(
        FmuBuilder,
        _SPACE3.format(cls=module.title().replace("_", "")),
        folder,
        module,
        canHandleVariableCommunicationStepSize=True,
    )


def build_me3(folder, module="cosim_me3"):
    """An FMI 3.0 model-exchange-only FMU (pythonfmu3)."""
    from pythonfmu3 import FmuBuilder

    return _build(FmuBuilder, _ME3.format(cls=module.title().replace("_", "")), folder, module)


def without_platform(fmu, dest, platform):
    """A copy of ``fmu`` without ``binaries/<platform>/``: an FMU built for the other platforms
    only."""
    dest = Path(dest)
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for item in src.infolist():
            if not item.filename.startswith(f"binaries/{platform}/"):
                out.writestr(item, src.read(item.filename))
    return dest


def fmi1_fmu(dest, name="old_gain"):
    """An FMI 1.0 co-simulation FMU's archive: its model description (valid FMI 1.0), no binary."""
    dest = Path(dest)
    with zipfile.ZipFile(dest, "w") as out:
        out.writestr("modelDescription.xml", _FMI1_DESCRIPTION.format(name=name))
    return dest


_C_LAG32 = r"""
/* CLag32: y32 = gain32 * u32 (Float32), y64 = Euler integral of u64 (x += u64 dt in the step),
   yt = the communication point the step started from. Returns fmi3Error, logged, when u64 > 1e6. */
#include <stdio.h>
#include <stdlib.h>
#include "fmi3Functions.h"

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    fmi3Float32 gain32, u32, y32;
    fmi3Float64 u64, y64, x, yt, time;
} Lag;

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    Lag *c = calloc(1, sizeof(Lag));
    c->env = env;
    c->log = log;
    c->gain32 = 2.0f;
    return c;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
    fmi3Float64 tolerance, fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ((Lag*)instance)->time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { return fmi3OK; }

fmi3Status fmi3Terminate(fmi3Instance instance) { return fmi3OK; }

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float32 values[], size_t nValues) {
    Lag *c = instance;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 1) c->gain32 = values[i];
        else if (vr[i] == 2) c->u32 = values[i];
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Lag *c = instance;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 3) c->u64 = values[i];
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float32 values[], size_t nValues) {
    Lag *c = instance;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 1) values[i] = c->gain32;
        else if (vr[i] == 2) values[i] = c->u32;
        else if (vr[i] == 4) values[i] = c->y32;
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Lag *c = instance;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 0) values[i] = c->time;
        else if (vr[i] == 3) values[i] = c->u64;
        else if (vr[i] == 5) values[i] = c->y64;
        else if (vr[i] == 6) values[i] = c->yt;
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
    fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn,
    fmi3Float64* lastSuccessfulTime) {
    Lag *c = instance;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = t;
    if (c->u64 > 1e6) {
        char message[128];
        snprintf(message, sizeof message, "u64 = %g is too large", c->u64);
        if (c->log) c->log(c->env, fmi3Error, "logStatusError", message);
        return fmi3Error;
    }
    c->x += c->u64 * h;
    c->y64 = c->x;
    c->y32 = c->gain32 * c->u32;
    c->yt = t;
    c->time = t + h;
    *lastSuccessfulTime = c->time;
    return fmi3OK;
}
"""

_C_LAG32_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="CLag32" instantiationToken="{5b1e0b6c-4a0e-4c1e-9d7a-1f3c0a9e3232}">
  <CoSimulation modelIdentifier="CLag32" canHandleVariableCommunicationStepSize="true"/>
  <LogCategories><Category name="logStatusError"/></LogCategories>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float32 name="gain32" valueReference="1" causality="parameter" variability="fixed" start="2"/>
    <Float32 name="u32" valueReference="2" causality="input" start="0"/>
    <Float64 name="u64" valueReference="3" causality="input" start="0"/>
    <Float32 name="y32" valueReference="4" causality="output"/>
    <Float64 name="y64" valueReference="5" causality="output"/>
    <Float64 name="yt" valueReference="6" causality="output"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4"/>
    <Output valueReference="5"/>
    <Output valueReference="6"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="5"/>
    <InitialUnknown valueReference="6"/>
  </ModelStructure>
</fmiModelDescription>
"""


def build_c_lag32(folder):
    """The C FMI 3.0 FMU CLag32.fmu, compiled here with gcc.

    The FMI 3.0 API has some 80 functions and an importer looks every one of them up; the ones this
    model does not implement are compiled as stubs that return fmi3Error (their names are read from
    the standard's header, their signatures do not matter to a lookup and they are never called).
    """
    import fmpy

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    headers = Path(fmpy.__file__).parent / "c-code"
    (folder / "lag32.c").write_text(_C_LAG32, encoding="utf-8")
    declared = re.findall(
        r"FMI3_Export\s+\w+TYPE\s+(fmi3\w+)\s*;", (headers / "fmi3Functions.h").read_text()
    )
    implemented = set(re.findall(r"^\S.*?\b(fmi3\w+)\(", _C_LAG32, re.MULTILINE))
    stubs = "".join(
        f"int {name}(void) {{ return 3; }}\n" for name in declared if name not in implemented
    )
    (folder / "stubs.c").write_text(stubs, encoding="utf-8")
    binary = folder / "CLag32.so"
    subprocess.run(
        [
            "gcc",
            "-shared",
            "-fPIC",
            "-O2",
            "-Wall",
            f"-I{headers}",
            "-o",
            str(binary),
            str(folder / "lag32.c"),
            str(folder / "stubs.c"),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    fmu = folder / "CLag32.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as out:
        out.writestr("modelDescription.xml", _C_LAG32_DESCRIPTION)
        out.write(binary, f"binaries/{fmpy.platform_tuple}/CLag32.so")
        out.write(folder / "lag32.c", "sources/lag32.c")
    return fmu
