"""Package the paper's controller as an FMI 2.0 co-simulation FMU (``python -m cosim export-fmu``).

The FMU is the native controller a run would fly, built from the scenario's
:class:`~cosim.runs.assemble.FlightPlan` as a run builds it (its design, the airframe trimmed at the
scenario's ``[initial]`` condition, the controller at the scenario's rate, rho, delta and mode),
with its folded matrices baked into the FMU's resources as float64 (npz, exact) and stepped by the
slave :mod:`cosim.controllers.fmu_slave.ism_uio_slave` (numpy and pythonfmu only) with the
same arithmetic. Its variables are named like the harness's signals and commands, absolute values,
so a scenario maps it name = name; how it is stepped is in the slave's docstring.

Without a scenario the FMU is the paper's design point (``[initial]`` defaults: 263 t, 92.6 m/s,
600 m, level) with the default ``[controller]`` (paper gains, rho = 2, the default delta, fixed rho)
at the default 120 Hz.
"""

import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from cosim import __version__
from cosim.controllers.fmu_slave import ism_uio_slave as slave
from cosim.controllers.ism_uio import IsmUioController
from cosim.infra.errors import InputError, ScenarioError
from cosim.infra.outputs import atomic_path, check_output_file
from cosim.infra.provenance import hash_object, stamp
from cosim.runs.assemble import assemble

#: The FMU's model name and identifier (its binaries are ``binaries/<platform>/IsmUio.*``).
MODEL_NAME = slave.IsmUio.__name__
#: ``--scenario`` not given: the schema's defaults (scenarios/README.md) with this name.
DEFAULT_SCENARIO_TOML = """\
[scenario]
name = "export_fmu_default"
verifies = "the paper's design point with the default [controller], as export-fmu bakes it"
duration_s = 1.0
"""
DEFAULT_SOURCE = "(default: the paper's design point, default [controller])"


@dataclass(frozen=True)
class ExportedFmu:
    """What :func:`export_fmu` wrote.

    Attributes
    ----------
    path : Path
        The FMU file.
    size_bytes : int
    seconds : float
        Wall time of the export (design, trim, build, write), s.
    controller : cosim.controllers.ism_uio.IsmUioController
        The native controller baked in (the one a run of the scenario flies).
    trim : cosim.plants.actuators.TrimPoint
        The airframe trim the design was sampled about.
    provenance : dict
        As in the FMU's ``resources/ism_uio_provenance.json``.
    """

    path: Path
    size_bytes: int
    seconds: float
    controller: IsmUioController
    trim: object
    provenance: dict


def check_fmu_path(out, option="--out", force=False):
    """Refuse, before anything is built, an ``out`` that is not a writable ``*.fmu`` file path, or
    an existing file there that this exporter did not write (unless ``force``)."""
    out = Path(out)
    if out.suffix.lower() != ".fmu":
        raise InputError(
            out,
            option,
            "must name a file ending in .fmu (an FMU is a zip archive named *.fmu); "
            "nothing written",
        )
    check_output_file(out, option, kind="fmu", force=force)


def export_scenario(scenario_path=None, gains=None):
    """The scenario whose controller is exported: ``scenario_path`` (``--gains`` overriding its
    ``controller.gains``), or the default (see the module docstring). Raises ScenarioError."""
    from cosim.config.scenario import load_scenario

    overrides = None if gains is None else {"controller.gains": gains}
    if scenario_path is not None:
        scenario = load_scenario(scenario_path, overrides=overrides)
    else:
        # The schema's defaults, parsed as any scenario file is (so they are the defaults a run
        # reads).
        with tempfile.TemporaryDirectory(prefix="cosim-export-fmu-") as tmp:
            path = Path(tmp) / "export_fmu_default.toml"
            path.write_text(DEFAULT_SCENARIO_TOML, encoding="utf-8")
            scenario = replace(load_scenario(path, overrides=overrides), source=DEFAULT_SOURCE)
    kind = getattr(scenario.controller, "kind", "ism_uio")
    if kind != "ism_uio":
        raise ScenarioError(
            scenario.source,
            "controller.kind",
            'export-fmu packages the paper\'s law (kind = "ism_uio"); this scenario flies '
            f"{kind!r}",
        )
    if scenario.input_filter_hz is not None:
        raise ScenarioError(
            scenario.source,
            "controller.input_filter_hz",
            "the input filter is the harness's loop, not the law: the exported FMU would fly "
            "without it; remove the key to export the law alone",
        )
    c = scenario.controller
    if getattr(c, "airspeed", None) == "complementary":
        raise ScenarioError(
            scenario.source,
            "controller.airspeed",
            "the complementary airspeed filter is the harness's loop, not the law: the exported "
            "FMU reads vtas_mps as given; remove the key to export the law alone",
        )
    for key in ("allocation", "rho_authority"):
        if getattr(c, key, None) is not None:
            raise ScenarioError(
                scenario.source,
                f"controller.{key}",
                "not packaged by export-fmu (its slave flies the fixed allocation and a fixed or "
                "adaptive rho as designed); remove the key to export",
            )
    return scenario


def baked_values(controller, trim):
    """The slave's ``ism_uio_design.npz``: the controller's folded matrices and scalars as float64
    (NaN for the adaptive gains of a law that does not adapt), and the trim the inputs start at."""
    ad = controller.adaptive
    values = {
        "M": controller.M,
        "u_nl": controller.u_nl,
        "z0_map": controller.z0_map,
        "rate_hz": controller.rate_hz,
        "n": controller.n,
        "l": controller.l,
        "rho": controller.rho,
        "delta": controller.delta,
        "eps0": controller.eps0,
        "eps_gain": controller.eps_gain,
        "adaptive_on": controller.mode == "adaptive",
        "q_trim_rad_s": 0.0,
        "vtas_trim_mps": trim.vtas_mps,
        "theta_trim_rad": trim.theta_rad,
        "fpa_trim_rad": trim.fpa_rad,
        "elevator_trim_rad": trim.elevator_rad,
        "stabilizer_trim_rad": trim.stabilizer_rad,
        "epr_trim": trim.epr,
    }
    for key in ("delta_a", "norm_GC", "norm_GCA", "p0", "eta", "lambda_0"):
        values[key] = ad.get(key, float("nan"))
    assert set(values) == set(slave.ARRAY_KEYS) | set(slave.SCALAR_KEYS)
    return {k: np.asarray(v) for k, v in values.items()}


def _provenance(scenario, controller, trim, design_json, design_source):
    import pythonfmu

    stamped = stamp()
    design_hash = hash_object(design_json)
    rate = controller.rate_hz
    gains = design_json.get("gains")
    ini = scenario.initial
    rho_text = (
        "adaptive rho of (47), (50)"
        if controller.mode == "adaptive"
        else f"{controller.mode} rho = {controller.rho:g}"
    )
    description = (
        "The seed paper's ISM/UIO fault-tolerant controller (UIO, integral sliding mode, fixed "
        "allocation, "
        f"PI autothrottle), {gains} gains, {rho_text}, delta = {controller.delta:g}, sampled at "
        f"{rate} Hz "
        f"about the JSBSim B747 trimmed at {ini.mass_kg:g} kg, {ini.vtas_mps:g} m/s, "
        f"{ini.altitude_m:g} m, "
        f"FPA {ini.fpa_deg:g} deg; design sha256 {design_hash[:12]}. Inputs and outputs absolute "
        f"(SI, rad); doStep by 1/{rate} s only."
    )
    return {
        "generator": "python -m cosim export-fmu",
        "cosim_version": __version__,
        "git_revision": stamped["git_revision"],
        "packages": {**stamped["packages"], "pythonfmu": pythonfmu.__version__},
        "scenario": {
            "source": scenario.source,
            "name": scenario.name,
            "hash": scenario.hash,
            "airframe": scenario.airframe,
            "initial": asdict(scenario.initial),
            "timing": asdict(scenario.timing),
            "controller": asdict(scenario.controller),
        },
        "design": {
            "source": design_source,
            "hash": design_hash,
            "gains": gains,
            "provenance": design_json.get("provenance"),
        },
        "trim": trim.to_dict(),
        "controller": {
            "law": "ism_uio",
            "mode": scenario.controller.mode,
            "rho": controller.rho,
            "delta": controller.delta,
            "rate_hz": rate,
            "step_size_s": 1.0 / rate,
            "n": controller.n,
            "l": controller.l,
            "eps0": controller.eps0,
            "discretization": "exact zero-order hold on measurements and reference (expm)",
        },
        "interface": {
            "inputs": [name for name, _ in slave.INPUTS],
            "outputs": [name for name, _ in slave.COMMANDS]
            + (["sigma"] if controller.l == 1 else [f"sigma{i}" for i in range(controller.l)]),
            "values": 'absolute, SI units and rad (the harness\'s controller.signals = "absolute")',
            "timing": f"set the inputs at t, doStep(t, 1/{rate}), read the outputs: the commands "
            "held over "
            f"[t, t + 1/{rate}); any other step size: fmi2Discard, nothing computed",
            "initial_state": "from the inputs of the first doStep (the harness's initial_state of "
            "tick 0)",
        },
        "model_description": {
            "description": description,
            "author": "cosim export-fmu",
            "version": f"cosim {__version__}, design {design_hash[:12]}",
            "generation_tool": f"cosim {__version__} export-fmu (git {stamped['git_revision']}), "
            f"PythonFMU {pythonfmu.__version__}",
        },
    }


def _build(folder, controller, trim, provenance):
    """Build the FMU in ``folder`` with pythonfmu; returns its path."""
    from pythonfmu import FmuBuilder

    src = folder / "src"
    src.mkdir()
    script = src / Path(slave.__file__).name
    shutil.copyfile(slave.__file__, script)
    np.savez(src / slave.DESIGN_FILE, **baked_values(controller, trim))
    (src / slave.PROVENANCE_FILE).write_text(
        json.dumps(provenance, indent=2) + "\n", encoding="utf-8"
    )
    dest = folder / f"{MODEL_NAME}.fmu"
    # The builder imports the script as a top-level module from its folder and leaves both behind.
    # Build from this copy (not one an FMU instance of this process imported), then put back what
    # was there, so a later instance imports the module from its own FMU.
    path_before = list(sys.path)
    loaded = sys.modules.pop(script.stem, None)
    try:
        FmuBuilder.build_FMU(
            script,
            dest=dest,
            project_files=[src / slave.DESIGN_FILE, src / slave.PROVENANCE_FILE],
            canHandleVariableCommunicationStepSize=False,
        )
    finally:
        sys.path[:] = path_before
        sys.modules.pop(script.stem, None)
        if loaded is not None:
            sys.modules[script.stem] = loaded
    fixed = folder / f"{MODEL_NAME}.fixed.fmu"
    add_initial_unknowns(dest, fixed)
    return fixed


def add_initial_unknowns(fmu_in, fmu_out):
    """Copy the FMU ``fmu_in`` to ``fmu_out`` with ``ModelStructure/InitialUnknowns`` listing every
    output.

    FMI 2.0 (section 2.2.8) wants there every output whose ``initial`` is ``approx`` or
    ``calculated``, which is the default of an output without a start value; pythonfmu 0.7 leaves
    the element out, so FMPy's ``validate_fmu`` refuses its FMUs. Each output is listed without a
    ``dependencies`` attribute: it may depend on every known (the conservative reading; the slave's
    first outputs are computed from the inputs of the first step).
    """
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmu_in) as zin:
        xml = zin.read("modelDescription.xml").decode("utf-8")
        outputs = ET.fromstring(xml).find("ModelStructure/Outputs")
        indices = [u.get("index") for u in (outputs if outputs is not None else [])]
        if not indices or "<InitialUnknowns" in xml or xml.count("</Outputs>") != 1:
            raise RuntimeError("pythonfmu's modelDescription.xml is not the one expected")
        listed = "".join(f'\n\t\t\t<Unknown index="{i}"/>' for i in indices)
        xml = xml.replace(
            "</Outputs>", f"</Outputs>\n\t\t<InitialUnknowns>{listed}\n\t\t</InitialUnknowns>"
        )
        with zipfile.ZipFile(fmu_out, "w", compression=zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                data = xml.encode("utf-8") if info.filename == "modelDescription.xml" else None
                zout.writestr(info, data if data is not None else zin.read(info))


def export_fmu(out, gains=None, scenario_path=None, force=False):
    """Write the FMU of the scenario's controller to ``out``, atomically.

    Parameters
    ----------
    out : path
        The FMU file (``*.fmu``); refused before anything is built when it cannot be written.
    gains : {"paper", "synthesized"}, optional
        The gain set; default: the scenario's (``paper`` without a scenario).
    scenario_path : path, optional
        A scenario whose ``[initial]``, ``[timing] controller_rate_hz`` and ``[controller]`` decide
        the trim, the rate and the law; default: see the module docstring.
    force : bool
        Replace a file at ``out`` that is not an FMU this exporter wrote.

    Returns
    -------
    ExportedFmu

    Raises
    ------
    InputError
        A bad ``out`` or scenario, a gain set given with an artifact, a trim failure.
    """
    start = time.perf_counter()
    out = Path(os.path.abspath(out))
    check_fmu_path(out, force=force)
    scenario = export_scenario(scenario_path, gains)
    plan = assemble(scenario)
    with plan.airframe() as plant:
        trim = plan.trim(plant)
    controller = plan.build_controller(trim)
    provenance = _provenance(scenario, controller, trim, plan.design.json, plan.design.source)
    with tempfile.TemporaryDirectory(prefix="cosim-export-fmu-") as tmp:
        built = _build(Path(tmp), controller, trim, provenance)
        with atomic_path(out) as part:
            shutil.copyfile(built, part)
    return ExportedFmu(
        path=out,
        size_bytes=os.path.getsize(out),
        seconds=time.perf_counter() - start,
        controller=controller,
        trim=trim,
        provenance=provenance,
    )
