"""The nonlinear B747 airframe in JSBSim, as a fixed-step co-simulation plant.

This is the only module in cosim that imports :mod:`jsbsim`. The airframe is loaded from the
project's ``aircraft/`` folder (``aircraft/b747_ftc`` by default); the zero-power placeholder engine
and its "direct" thruster come from the installed jsbsim package's ``engine/`` folder.

Life cycle (FMI-like): construct -> ``trim()`` -> (``set_inputs``, ``step``, ``outputs``)* -> close,
normally inside a ``with`` block. Time is ``step_count / rate_hz`` from an integer counter, reset to
zero by ``trim()``. All values crossing this interface are absolute, SI and radians.

``JSBSimPlant(ladder=...)`` removes airframe effects one at a time for issue 14's assumption ladder
(:data:`LADDER_SWITCHES`, :data:`LADDER_EFFECTS`, :func:`ladder_switches`; the airframe's switches
are documented in aircraft/b747_ftc/README.md, "Assumption ladder").
"""

import hashlib
import math
import os

import jsbsim
import numpy as np

from cosim import PROJECT_ROOT
from cosim.infra.errors import InputError, PlantFailure, TrimError, UnknownSurfaceError
from cosim.infra.units import FT_PER_M, KG_PER_LBM, LBM_PER_KG, M_PER_FT, RAD_PER_DEG
from cosim.plants import actuators as act
from cosim.plants.actuators import SurfaceLimits, TrimPoint
from cosim.plants.interface import COMMAND_NAMES, OUTPUT_NAMES, SURFACES

__all__ = [
    "JSBSimPlant",
    "PlantFailure",
    "TrimPoint",
    "SurfaceLimits",
    "OUTPUT_NAMES",
    "COMMAND_NAMES",
    "SURFACES",
    "INTEGRATORS",
    "FLAP_DEG",
    "LADDER_SWITCHES",
    "LADDER_EFFECTS",
    "ladder_switches",
]


#: JSBSim property read for each output, and the factor converting it to SI.
_OUTPUT_PROPERTIES = (
    ("velocities/q-rad_sec", 1.0),
    ("velocities/vt-fps", M_PER_FT),
    ("aero/alpha-rad", 1.0),
    ("attitude/theta-rad", 1.0),
    ("flight-path/gamma-rad", 1.0),
    ("position/h-sl-meters", 1.0),
    ("fcs/elevator-pos-rad", 1.0),
    ("fcs/stabilizer-pos-rad", 1.0),
    ("propulsion/epr", 1.0),
)
_INPUT_PROPERTIES = ("fcs/elevator-cmd-rad", "fcs/stabilizer-cmd-rad", "fcs/epr-cmd")

#: Integrators (FGPropagate's eIntegrateType numbering): Adams-Bashforth 4 for the rotational and
#: translational rates and the position, Buss' first-order augmented scheme for the attitude
#: quaternion. JSBSim's defaults drift on long runs (JSBSim PR #1453); see DESIGN.md.
INTEGRATORS = {
    "simulation/integrator/rate/rotational": (5, "Adams-Bashforth 4"),
    "simulation/integrator/rate/translational": (5, "Adams-Bashforth 4"),
    "simulation/integrator/position/rotational": (6, "Buss 1"),
    "simulation/integrator/position/translational": (5, "Adams-Bashforth 4"),
}

#: Flap setting of every cosim run (deg): B747 flap detent 20, an approach setting whose placard
#: speed (230 kt) is above the design point's 180 kt; the calibration holds at this setting only.
FLAP_DEG = 20.0

#: Latitude of the initial position (deg). JSBSim's WGS84 gravity (with the centrifugal term) is
#: 9.8045 m/s^2 at 45 deg N and 600 m, the paper's dVdot/dtheta entry being 9.8046.
LATITUDE_DEG = 45.0

#: Trim modes of FGFDMExec.do_trim: 0 longitudinal, 1 full.
TRIM_MODE_LONGITUDINAL = 0

#: After trimming, the accelerations must still be this small with the public command path
#: (fcs/trim-mode = 0), i.e. the trimmer's FCS path and ours agree (JSBSim issue #1440). JSBSim's
#: trimmer converges to 1e-3 ft/s^2 (u, w) and 1e-4 rad/s^2 (q); these limits are 3x looser.
_CONSISTENCY_LIMITS = {
    "accelerations/udot-ft_sec2": 3e-3,
    "accelerations/wdot-ft_sec2": 3e-3,
    "accelerations/qdot-rad_sec2": 3e-4,
}

_ACTUATOR_NAMES = {"elevator": "fcs/elevator-actuator", "stabilizer": "fcs/stabilizer-actuator"}
_EFFECTIVENESS = {
    "elevator": "aero/elevator-effectiveness",
    "stabilizer": "aero/stabilizer-effectiveness",
}

_TURBULENCE_TYPES = {"milspec": 3, "tustin": 4}

# --- assumption ladder (issue 14; aircraft/b747_ftc/README.md, "Assumption ladder")
# -------------------

#: The plant's ladder switches, each removing one airframe effect the paper's linear model leaves
# out. : All False is the full airframe. ``no_actuator_lag`` selects the actuators' unlagged twins :
# (fcs/params/<actuator>-lag-off); ``no_actuator_limits`` lifts every rate limit and clip (the :
# fcs/params figures, after the trim); the other four are airframe properties (below).
LADDER_SWITCHES = (
    "no_actuator_lag",
    "no_actuator_limits",
    "air_held",
    "thrust_lapse_held",
    "aero_linear",
    "fault_deviation_only",
)

_LADDER_PROPERTIES = {
    "air_held": "cosim/ladder/air-held",
    "thrust_lapse_held": "cosim/ladder/thrust-lapse-held",
    "aero_linear": "cosim/ladder/aero-linear",
    "fault_deviation_only": "cosim/ladder/fault-deviation-only",
}

#: Issue 14's effects (its table's order, design model to full airframe) -> the switches that remove
#: each from the airframe. ``rigid_body`` has none: it is the JSBSim airframe itself (below it the
#: ladder flies the linear plant); its rung is the airframe with the three effects above it removed.
LADDER_EFFECTS = {
    "actuator_dynamics": ("no_actuator_lag",),
    "actuator_limits": ("no_actuator_limits",),
    "rigid_body": (),
    "atmosphere": ("air_held", "thrust_lapse_held"),
    "aero_nonlinearity": ("aero_linear",),
    "fault_model": ("fault_deviation_only",),
}

#: Values at trim the switches need, written after each trim: airframe property <- the JSBSim
#: property read at the trimmed state. Written only where the airframe declares them.
_TRIM_VALUES = (
    ("cosim/trim/alpha-rad", "aero/alpha-rad"),
    ("cosim/trim/alpha-lift-rad", "aero/alpha-lift-table-rad"),
    ("cosim/trim/stall-drag", "aero/stall-drag-table"),
    ("cosim/trim/cl-wb-undamaged", "aero/cl-wb-undamaged"),
    ("cosim/trim/rho-slugs_ft3", "atmosphere/rho-slugs_ft3"),
    ("cosim/trim/a-fps", "atmosphere/a-fps"),
    ("cosim/trim/delta", "atmosphere/delta"),
    ("cosim/trim/elevator-rad", "fcs/elevator-pos-rad"),
    ("cosim/trim/stabilizer-rad", "fcs/stabilizer-pos-rad"),
)
#: Slopes d/d alpha at trim of the tables the aero-linear switch replaces by their tangent: airframe
#: property <- the table's property. Central differences at +-_SLOPE_STEP_RAD: the tables are
# piecewise : linear with breakpoints >= 2 deg apart, so the difference is the segment's slope (to
# ~1e-13); a trim : within 1e-3 rad (0.06 deg) of a breakpoint gets the mean of the two segments'
# slopes.
_TRIM_SLOPES = (
    ("cosim/trim/alpha-lift-slope", "aero/alpha-lift-table-rad"),
    ("cosim/trim/stall-drag-slope", "aero/stall-drag-table"),
)
_SLOPE_STEP_RAD = 1e-3

#: With no_actuator_limits every rate limit (rad/s, EPR/s), position limit (rad) and EPR limit is
# this : far out: no command reaches it, so FGActuator's rate limiter and clip pass their input
# unchanged.
_NO_LIMIT = 1e6

#: The trimmed accelerations with the switches on must equal those without to this (ft/s^2,
# rad/s^2): : every switched term equals the original at trim (README.md, "Assumption ladder"),
# measured to the : last bit; a wrong switched term moves them by far more (a 1e-6 error in a
# coefficient ~1e-4).
_LADDER_TRIM_TOL = 1e-9


def ladder_switches(removed=()):
    """The ``ladder=`` mapping of :class:`JSBSimPlant` that removes the named effects from the
    airframe.

    Parameters
    ----------
    removed : iterable of str
        Effect names of :data:`LADDER_EFFECTS` (issue 14's ladder), e.g. ``("atmosphere",
        "aero_nonlinearity", "fault_model")`` for the ``rigid_body`` rung. ``rigid_body`` itself
        cannot be removed from the airframe.

    Returns
    -------
    dict
        Every switch of :data:`LADDER_SWITCHES` -> bool.

    Raises
    ------
    InputError
        An unknown effect, or ``rigid_body``.
    """
    switches = dict.fromkeys(LADDER_SWITCHES, False)
    for effect in removed:
        if effect not in LADDER_EFFECTS:
            raise InputError(
                "ladder", effect, f"unknown effect; expected one of {list(LADDER_EFFECTS)}"
            )
        if not LADDER_EFFECTS[effect]:
            raise InputError(
                "ladder",
                effect,
                "is the JSBSim airframe itself: without it the ladder flies the linear plant",
            )
        for name in LADDER_EFFECTS[effect]:
            switches[name] = True
    return switches


_isfinite = math.isfinite


def aircraft_folder(aircraft):
    """Folder of the named airframe under the project's ``aircraft/``."""
    return PROJECT_ROOT / "aircraft" / aircraft


def _file_hashes(folder):
    hashes = {}
    for path in sorted(folder.glob("*.xml")):
        hashes[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    return hashes


class JSBSimPlant:
    """The project's JSBSim B747 airframe behind the cosim Plant interface.

    Parameters
    ----------
    aircraft : str
        Folder name under ``aircraft/`` ("b747_ftc" or "b747_ftc_uncalibrated").
    rate_hz : int
        Fixed step rate (Hz); one :meth:`step` advances 1 / rate_hz seconds.
    actuators : mapping, optional
        Surface -> overrides {"rate_limit_deg_s", "lag_s", "min_deg", "max_deg"} of
        :data:`cosim.plants.actuators.DEFAULT_ACTUATORS`, applied before trimming.
    turbulence : mapping, optional
        None, or {"kind": "milspec" | "tustin", "wind_speed_mps" (at 20 ft) or "severity" (1-7),
        "seed": int}.
    epr_lag_s : float, optional
        First-order EPR lag (s) of the engines; default :data:`cosim.plants.actuators.EPR_LAG_S`.
    ladder : mapping, optional
        Assumption-ladder switches, {name: bool} over :data:`LADDER_SWITCHES` (missing names are
        False; :func:`ladder_switches` builds one from issue 14's effect names). None (default) is
        the full airframe, flown exactly as before the switches existed (so is ``{}``: every switch
        off). Every :meth:`trim` trims the full airframe, captures the values at trim the switches
        need (``cosim/trim/*``), then turns the switches on, removing their effects from the first
        :meth:`step` on; so the trim point is the same with every switch. It raises TrimError if the
        switched airframe is not balanced there. :meth:`surface_limits` keeps the configured figures
        with ``no_actuator_limits`` (the faults' runaway stops stay the airframe's).
    """

    def __init__(
        self,
        aircraft="b747_ftc",
        rate_hz=120,
        actuators=None,
        turbulence=None,
        epr_lag_s=None,
        ladder=None,
    ):
        folder = aircraft_folder(aircraft)
        if not (folder / f"{aircraft}.xml").is_file():
            raise InputError("aircraft", aircraft, f"no airframe {folder / (aircraft + '.xml')}")
        if int(rate_hz) != rate_hz or rate_hz <= 0:
            raise InputError("plant", "rate_hz", f"must be a positive integer, got {rate_hz!r}")
        self.aircraft = aircraft
        self.rate_hz = int(rate_hz)
        self._steps = 0
        self._limits = {}
        actuators = dict(actuators or {})
        unknown = set(actuators) - set(SURFACES)
        if unknown:
            raise InputError(
                "actuators",
                ",".join(sorted(unknown)),
                f"unknown surface; expected one of {SURFACES}",
            )
        for surface in SURFACES:
            try:
                self._limits[surface] = act.with_overrides(
                    act.DEFAULT_ACTUATORS[surface], actuators.get(surface)
                )
            except ValueError as exc:
                raise InputError("actuators", surface, str(exc)) from None
        self._turbulence = self._check_turbulence(turbulence)
        self.epr_lag_s = act.EPR_LAG_S if epr_lag_s is None else float(epr_lag_s)
        if not self.epr_lag_s > 0.0:
            raise InputError("engine", "lag_s", f"must be > 0, got {epr_lag_s!r}")

        root = jsbsim.get_default_root_dir()
        jsbsim.FGJSBBase().debug_lvl = 0  # process-wide: no start-up banner on stdout
        self._fdm = jsbsim.FGFDMExec(str(PROJECT_ROOT), None)
        self._fdm.set_debug_level(0)
        self._fdm.disable_output()
        self._fdm.set_aircraft_path("aircraft")
        self._fdm.set_engine_path(os.path.join(root, "engine"))
        self._fdm.set_systems_path(os.path.join("aircraft", aircraft))
        if not self._fdm.load_model(aircraft):
            raise PlantFailure(f"JSBSim could not load aircraft/{aircraft}")
        self._fdm.set_dt(1.0 / self.rate_hz)
        self._check_thrust_law()
        pm = self._fdm.get_property_manager()
        self._node = lambda name: pm.get_node(name, False)
        self._out_nodes = [self._node(name) for name, _ in _OUTPUT_PROPERTIES]
        self._in_nodes = [self._node(name) for name in _INPUT_PROPERTIES]
        if any(n is None for n in self._out_nodes + self._in_nodes):
            raise PlantFailure(
                f"aircraft/{aircraft} lacks the public properties of the cosim contract"
            )
        self._ladder = self._check_ladder(ladder)
        self._ladder_trim_values = None
        # Bound methods, looked up once: the stepping calls below run 120+ times per simulated
        # second.
        self._out_getters = [n.get_double_value for n in self._out_nodes]
        if [scale for _, scale in _OUTPUT_PROPERTIES] != [1.0, M_PER_FT] + [1.0] * 7:
            raise AssertionError("outputs() is unrolled for vt as the only scaled output")
        self._in_setters = [n.set_double_value for n in self._in_nodes]
        self._vt_getter = self._out_getters[1]
        self._run = self._fdm.run
        self._apply_actuator_params()
        self.trim_point = None
        self._closed = False

    # --- life cycle -----------------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Release the JSBSim instance."""
        if not self._closed:
            self._fdm = None
            self._run = self._vt_getter = None  # the cached bound methods hold the instance
            self._out_getters = self._in_setters = self._out_nodes = self._in_nodes = None
            self._closed = True

    @property
    def time_s(self):
        """Simulated time since trim (s), from the integer step counter."""
        return self._steps / self.rate_hz

    @property
    def step_count(self):
        return self._steps

    # --- set-up ---------------------------------------------------------------------------------
    @staticmethod
    def _check_turbulence(turbulence):
        if not turbulence:
            return None
        kind = turbulence.get("kind")
        if kind not in _TURBULENCE_TYPES:
            raise InputError(
                "turbulence", "kind", f"must be one of {sorted(_TURBULENCE_TYPES)}, got {kind!r}"
            )
        if ("wind_speed_mps" in turbulence) == ("severity" in turbulence):
            raise InputError(
                "turbulence", "wind_speed_mps", "give exactly one of wind_speed_mps and severity"
            )
        # 1..7 as the scenario loader (cosim/config/scenario.py BOUNDS). JSBSim's FGWinds disables
        # its MIL-F-8785C models at severity 0, which the wind_speed_mps form writes (see
        # _set_turbulence): measured on jsbsim 1.3.3, that form flies no turbulence at all
        # (scenarios/README.md).
        if "severity" in turbulence and not 1 <= int(turbulence["severity"]) <= 7:
            raise InputError(
                "turbulence", "severity", "must be 1..7 (MIL-F-8785C probability of exceedance)"
            )
        if "wind_speed_mps" in turbulence and float(turbulence["wind_speed_mps"]) < 0.0:
            raise InputError("turbulence", "wind_speed_mps", "must be >= 0")
        return dict(turbulence)

    def _check_ladder(self, ladder):
        if ladder is None:
            return None
        unknown = set(ladder) - set(LADDER_SWITCHES)
        if unknown:
            raise InputError(
                "ladder",
                ",".join(sorted(unknown)),
                f"unknown switch; expected one of {LADDER_SWITCHES}",
            )
        switches = dict.fromkeys(LADDER_SWITCHES, False)
        for name, on in ladder.items():
            if not isinstance(on, bool):
                raise InputError("ladder", name, f"must be true or false, got {on!r}")
            switches[name] = on
        for name, on in switches.items():
            prop = _LADDER_PROPERTIES.get(name)
            if on and prop is not None and self._node(prop) is None:
                raise InputError("ladder", name, f"aircraft/{self.aircraft} has no switch {prop}")
        return switches

    @property
    def ladder(self):
        """The assumption-ladder switches {name: bool}, or None for the plain full airframe."""
        return None if self._ladder is None else dict(self._ladder)

    def _check_thrust_law(self):
        # The thrust law's constant lives in thrust.xml (so the XML stands alone for JSBSim users)
        # and in cosim/plants/actuators.py (for the linear plant); they must agree.
        lbf = self._fdm["propulsion/thrust-per-epr-lbf"]
        if abs(lbf * 4.4482216152605 / act.THRUST_PER_EPR_N - 1.0) > 1e-5:
            raise PlantFailure(
                f"thrust.xml K = {lbf} lbf disagrees with actuators.THRUST_PER_EPR_N"
            )

    def _apply_actuator_params(self):
        fdm = self._fdm
        for surface, lim in self._limits.items():
            fdm[f"fcs/params/{surface}-min-rad"] = lim.min_rad
            fdm[f"fcs/params/{surface}-max-rad"] = lim.max_rad
            fdm[f"fcs/params/{surface}-rate-rad_s"] = lim.rate_limit_rad_s
            # JSBSim's <lag> is the inverse time constant (rad/s). Its Tustin filter holds its
            # output at a zero bandwidth, so a zero lag selects the surface's unlagged twin
            # (flight_control.xml).
            fdm[f"fcs/params/{surface}-lag-rad_s"] = 1.0 / lim.lag_s if lim.lag_s > 0.0 else 0.0
            fdm[f"fcs/params/{surface}-lag-off"] = 0.0 if lim.lag_s > 0.0 else 1.0
        fdm["fcs/params/engine-lag-rad_s"] = 1.0 / self.epr_lag_s
        fdm["fcs/params/epr-min"] = act.EPR_MIN
        fdm["fcs/params/epr-max"] = act.EPR_MAX

    def _set_initial_conditions(self, mass_kg, vtas_mps, altitude_m, fpa_rad):
        fdm = self._fdm
        for prop, (value, _) in INTEGRATORS.items():
            fdm[prop] = value
        empty_kg = fdm["inertia/empty-weight-lbs"] * KG_PER_LBM
        if mass_kg <= empty_kg:
            raise InputError(
                "trim", "mass_kg", f"{mass_kg} kg is not above the empty mass {empty_kg:.0f} kg"
            )
        fdm["inertia/pointmass-weight-lbs[0]"] = (mass_kg - empty_kg) * LBM_PER_KG
        fdm["propulsion/fuel_freeze"] = 1
        fdm["gear/gear-cmd-norm"] = 0.0
        fdm["gear/gear-pos-norm"] = 0.0
        fdm["fcs/flap-setting-deg"] = FLAP_DEG
        fdm["ic/h-sl-ft"] = altitude_m * FT_PER_M
        fdm["ic/vt-fps"] = vtas_mps * FT_PER_M
        fdm["ic/gamma-rad"] = fpa_rad
        fdm["ic/lat-geod-deg"] = LATITUDE_DEG
        fdm["ic/long-gc-deg"] = 0.0
        fdm["ic/psi-true-deg"] = 0.0
        fdm["ic/phi-deg"] = 0.0
        fdm["ic/beta-deg"] = 0.0
        for rate in ("ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec"):
            fdm[rate] = 0.0
        fdm["fcs/elevator-cmd-rad"] = 0.0
        fdm["fcs/pitch-trim-cmd-norm"] = 0.0
        fdm["fcs/throttle-cmd-norm[0]"] = 0.3

    # --- trim -----------------------------------------------------------------------------------
    def trim(self, mass_kg=263000.0, vtas_mps=92.6, altitude_m=600.0, fpa_rad=0.0):
        """Trim with JSBSim's longitudinal trimmer, pitch trim on the stabilizer; returns a
        TrimPoint.

        Raises
        ------
        TrimError
            The trimmer did not converge (the message names the unbalanced axes), or the trimmed
            state is not balanced when flown through the public command path (JSBSim issue #1440).
        """
        fdm = self._fdm
        if self._ladder is not None:
            self._release_effects()  # every trim is the full airframe's
        self._set_initial_conditions(mass_kg, vtas_mps, altitude_m, fpa_rad)
        fdm["atmosphere/turb-type"] = 0  # trim in still air; turbulence is switched on afterwards
        fdm["fcs/trim-mode"] = 1
        fdm.run_ic()
        condition = f"{mass_kg:.0f} kg, {vtas_mps} m/s TAS, {altitude_m} m, fpa {fpa_rad} rad"
        try:
            fdm.do_trim(TRIM_MODE_LONGITUDINAL)
        except jsbsim.TrimFailureError as exc:
            raise TrimError(
                f"{self.aircraft} at {condition}: JSBSim trim did not converge "
                f"({self._unbalanced()}); {str(exc).strip()}"
            ) from None
        stabilizer_rad = fdm["fcs/stabilizer-pos-rad"]
        epr = fdm["propulsion/epr"]
        lim = self._limits["stabilizer"]
        if not lim.min_rad + 1e-6 < stabilizer_rad < lim.max_rad - 1e-6:
            raise TrimError(
                f"{self.aircraft} at {condition}: trim needs the stabilizer at its limit "
                f"({stabilizer_rad / RAD_PER_DEG:.2f} deg)"
            )
        if not act.EPR_MIN < epr < act.EPR_MAX:
            raise TrimError(
                f"{self.aircraft} at {condition}: trim needs EPR at its limit ({epr:.4f})"
            )
        # Hand the trimmed positions to the public command path and re-initialise from the trimmed
        # IC.
        fdm["fcs/stabilizer-cmd-rad"] = stabilizer_rad
        fdm["fcs/elevator-cmd-rad"] = 0.0
        fdm["fcs/epr-cmd"] = epr
        fdm["fcs/trim-mode"] = 0
        fdm["fcs/pitch-trim-cmd-norm"] = 0.0
        # The trimmer works on its own copy of the initial conditions: copy the trimmed state back.
        self._ic_from_current_state()
        fdm.run_ic()
        self._check_consistency(condition, stabilizer_rad, epr)
        if self._ladder is not None:
            self._hold_effects(
                (0.0, stabilizer_rad, epr), condition, (mass_kg, vtas_mps, altitude_m, fpa_rad)
            )
        if self._turbulence:
            self._set_turbulence()  # acts from the first step on
        self._steps = 0
        y = [float(v) for v in self.outputs()]
        self.trim_point = TrimPoint(
            mass_kg=float(fdm["inertia/weight-lbs"] * KG_PER_LBM),
            vtas_mps=y[1],
            altitude_m=y[5],
            alpha_rad=y[2],
            theta_rad=y[3],
            fpa_rad=y[4],
            elevator_rad=y[6],
            stabilizer_rad=y[7],
            epr=y[8],
            thrust_fraction=(y[8] - act.EPR_MIN) / (act.EPR_MAX - act.EPR_MIN),
        )
        return self.trim_point

    _STATE_TO_IC = (
        ("attitude/phi-rad", "ic/phi-rad"),
        ("attitude/theta-rad", "ic/theta-rad"),
        ("attitude/psi-rad", "ic/psi-true-rad"),
        ("velocities/u-fps", "ic/u-fps"),
        ("velocities/v-fps", "ic/v-fps"),
        ("velocities/w-fps", "ic/w-fps"),
        ("velocities/p-rad_sec", "ic/p-rad_sec"),
        ("velocities/q-rad_sec", "ic/q-rad_sec"),
        ("velocities/r-rad_sec", "ic/r-rad_sec"),
    )

    def _ic_from_current_state(self):
        # Euler angles first: JSBSim resolves ic/u,v,w-fps in the body axes of the current IC
        # attitude.
        fdm = self._fdm
        values = [(ic, fdm[state]) for state, ic in self._STATE_TO_IC]
        for ic, value in values:
            fdm[ic] = value

    # --- assumption ladder ----------------------------------------------------------------------
    def _release_effects(self):
        """All switches off and the configured actuator figures back: the full airframe."""
        fdm = self._fdm
        for prop in _LADDER_PROPERTIES.values():
            if self._node(prop) is not None:
                fdm[prop] = 0.0
        fdm["fcs/params/engine-lag-off"] = 0.0
        self._apply_actuator_params()

    def _hold_effects(self, commands, condition, flight_condition):
        """Capture the values at trim and turn the ladder's switches on (no re-initialisation).

        Called by :meth:`trim` once the full airframe is trimmed and re-initialised: the instance
        has gone through exactly the calls of a plain plant, the values are read at that state, and
        the switches act from the first :meth:`step` on. So with every switch off the flight is
        bit-for-bit the plain airframe's, and the trim point is the same with every switch. The
        tables' slopes are probed, and the switched airframe's balance at the trim checked, on a
        second, throw-away instance of the airframe (probing this one would move its initial
        conditions by rounding).
        """
        fdm = self._fdm
        values = {
            prop: fdm[source] for prop, source in _TRIM_VALUES if self._node(prop) is not None
        }
        x = np.array(
            [
                0.0,
                fdm["velocities/vt-fps"] * M_PER_FT,
                fdm["aero/alpha-rad"],
                fdm["attitude/theta-rad"],
            ]
        )
        values.update(
            self._probe_trim(x, commands, fdm["ic/h-sl-ft"], values, condition, flight_condition)
        )
        for prop, value in values.items():
            fdm[prop] = value
        self._switch_on(fdm, self._ladder)
        self._ladder_trim_values = values

    def _switch_on(self, fdm, switches):
        for name, prop in _LADDER_PROPERTIES.items():
            if switches[name]:
                fdm[prop] = 1.0
        if switches["no_actuator_lag"]:
            for actuator in ("elevator", "stabilizer", "engine"):
                fdm[f"fcs/params/{actuator}-lag-off"] = 1.0
        if switches["no_actuator_limits"]:
            for surface in SURFACES:
                fdm[f"fcs/params/{surface}-min-rad"] = -_NO_LIMIT
                fdm[f"fcs/params/{surface}-max-rad"] = _NO_LIMIT
                fdm[f"fcs/params/{surface}-rate-rad_s"] = _NO_LIMIT
            fdm["fcs/params/epr-min"] = -_NO_LIMIT
            fdm["fcs/params/epr-max"] = _NO_LIMIT

    def _probe_trim(self, x, commands, altitude_ft, values, condition, flight_condition):
        """On a second instance at the trimmed state x = [q, V, alpha, theta]: the tables' slopes
        {cosim/trim/*-slope: value}; raises TrimError if the switches move the accelerations."""
        slopes = {}
        with JSBSimPlant(self.aircraft, self.rate_hz, epr_lag_s=self.epr_lag_s) as probe:
            probe._set_initial_conditions(*flight_condition)
            fdm = probe._fdm
            step = np.array([0.0, 0.0, _SLOPE_STEP_RAD, 0.0])
            for prop, source in _TRIM_SLOPES:
                if probe._node(prop) is None:
                    continue
                probe._evaluate(x + step, commands, altitude_ft)
                upper = fdm[source]
                probe._evaluate(x - step, commands, altitude_ft)
                slopes[prop] = (upper - fdm[source]) / (2.0 * _SLOPE_STEP_RAD)
            probe._evaluate(x, commands, altitude_ft)
            full = [fdm[p] for p in _CONSISTENCY_LIMITS]
            for prop, value in {**values, **slopes}.items():
                fdm[prop] = value
            probe._switch_on(fdm, self._ladder)
            probe._evaluate(x, commands, altitude_ft)
            moved = [
                f"{p} {fdm[p]:.3g} (full airframe {a:.3g})"
                for p, a in zip(_CONSISTENCY_LIMITS, full)
                if abs(fdm[p] - a) > _LADDER_TRIM_TOL
            ]
        if moved:
            on = ", ".join(name for name, on in self._ladder.items() if on)
            raise TrimError(
                f"{self.aircraft} at {condition}: the ladder switches ({on}) move the trimmed "
                f"accelerations: {'; '.join(moved)}"
            )
        return slopes

    def _set_turbulence(self):
        turb = self._turbulence
        fdm = self._fdm
        fdm["simulation/randomseed"] = int(turb.get("seed", 0))
        fdm["atmosphere/turb-type"] = _TURBULENCE_TYPES[turb["kind"]]
        if "severity" in turb:
            fdm["atmosphere/turbulence/milspec/severity"] = int(turb["severity"])
        else:
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_ac"] = (
                float(turb["wind_speed_mps"]) * FT_PER_M
            )
            fdm["atmosphere/turbulence/milspec/severity"] = 0

    def _unbalanced(self):
        fdm = self._fdm
        parts = []
        for prop, label, unit in (
            ("accelerations/udot-ft_sec2", "udot (throttle/EPR axis)", "ft/s^2"),
            ("accelerations/wdot-ft_sec2", "wdot (alpha axis)", "ft/s^2"),
            ("accelerations/qdot-rad_sec2", "qdot (stabilizer axis)", "rad/s^2"),
        ):
            parts.append(f"{label} = {fdm[prop]:.3g} {unit}")
        return ", ".join(parts)

    def _check_consistency(self, condition, stabilizer_rad, epr):
        fdm = self._fdm
        bad = [
            f"{p} = {fdm[p]:.3g}" for p, limit in _CONSISTENCY_LIMITS.items() if abs(fdm[p]) > limit
        ]
        if (
            abs(fdm["propulsion/epr"] - epr) > 1e-9
            or abs(fdm["fcs/stabilizer-pos-rad"] - stabilizer_rad) > 1e-9
        ):
            bad.append("positions moved when the trim was handed to the command path")
        if bad:
            raise TrimError(
                f"{self.aircraft} at {condition}: trimmed state not balanced through the "
                f"public command path: {'; '.join(bad)}"
            )

    # --- derivative evaluation (for cosim.analysis.linearize)
    # ---------------------------------------------
    def state_derivatives(self, x, positions, altitude_m=None):
        """Time derivatives of the paper's state at a given state and surface/EPR positions.

        The state is written as initial conditions at the trimmed position and altitude and JSBSim
        evaluates all its models once without integrating (``run_ic``: integration is suspended, dt
        = 0; under JSBSim's trim status every actuator passes its command through, so positions
        equal commands). Nothing is advanced; the plant must be re-trimmed before it is flown again.

        Parameters
        ----------
        x : array_like (4)
            [q_rad_s, vtas_mps, alpha_rad, theta_rad] (body pitch rate, true airspeed, angle of
            attack, pitch angle); wings level, no sideslip.
        positions : array_like (3)
            [elevator_rad, stabilizer_rad, epr].
        altitude_m : float, optional
            Altitude above sea level (m); default the trimmed altitude. The paper's state has no
            altitude; another one shows what the atmosphere does at the same state (the ladder's
            tests).

        Returns
        -------
        xdot : ndarray (4)
            [qdot (rad/s^2), Vdot (m/s^2), alphadot (rad/s), thetadot (rad/s)].
        positions : ndarray (3)
            The positions JSBSim actually used (read back).
        """
        if self.trim_point is None:
            raise RuntimeError("trim() first: derivatives are evaluated at the trimmed altitude")
        altitude_m = self.trim_point.altitude_m if altitude_m is None else float(altitude_m)
        fdm = self._fdm
        self._evaluate(x, positions, altitude_m * FT_PER_M)
        u, v, w = fdm["velocities/u-fps"], fdm["velocities/v-fps"], fdm["velocities/w-fps"]
        qdot = fdm["accelerations/qdot-rad_sec2"]
        udot = fdm["accelerations/udot-ft_sec2"]
        vdot = fdm["accelerations/vdot-ft_sec2"]
        wdot = fdm["accelerations/wdot-ft_sec2"]
        vt = math.sqrt(u * u + v * v + w * w)
        vdot_mps2 = (u * udot + v * vdot + w * wdot) / vt * M_PER_FT
        alphadot = (u * wdot - w * udot) / (u * u + w * w)
        phi = fdm["attitude/phi-rad"]
        thetadot = fdm["velocities/q-rad_sec"] * math.cos(phi) - fdm[
            "velocities/r-rad_sec"
        ] * math.sin(phi)
        used = np.array(
            [fdm["fcs/elevator-pos-rad"], fdm["fcs/stabilizer-pos-rad"], fdm["propulsion/epr"]]
        )
        return np.array([qdot, vdot_mps2, alphadot, thetadot]), used

    def _evaluate(self, x, positions, altitude_ft):
        """Write the state x = [q, V, alpha, theta] (wings level) at ``altitude_ft`` as initial
        conditions with the commands ``positions`` and let JSBSim evaluate its models at it."""
        fdm = self._fdm
        q, vtas, alpha, theta = (float(v) for v in x)
        fdm["fcs/trim-mode"] = 0
        fdm["ic/h-sl-ft"] = altitude_ft
        fdm["ic/phi-rad"] = 0.0
        fdm["ic/theta-rad"] = theta
        fdm["ic/psi-true-rad"] = 0.0
        vtas_fps = vtas * FT_PER_M
        fdm["ic/u-fps"] = vtas_fps * math.cos(alpha)
        fdm["ic/v-fps"] = 0.0
        fdm["ic/w-fps"] = vtas_fps * math.sin(alpha)
        fdm["ic/p-rad_sec"] = 0.0
        fdm["ic/q-rad_sec"] = q
        fdm["ic/r-rad_sec"] = 0.0
        self.set_inputs(positions)
        # Terms in alpha-rate (the source variant's Cm_alphadot) use the previous evaluation's
        # accelerations: repeat the evaluation until qdot is at its fixed point.
        # JSBSim's trim status makes every actuator pass its command straight through.
        previous = None
        fdm.set_trim_status(True)
        try:
            for _ in range(6):
                fdm.run_ic()
                qdot = fdm["accelerations/qdot-rad_sec2"]
                if previous is not None and abs(qdot - previous) <= 1e-13 + 1e-11 * abs(qdot):
                    break
                previous = qdot
        finally:
            fdm.set_trim_status(False)

    # --- stepping -------------------------------------------------------------------------------
    def set_inputs(self, u):
        """Absolute commands [elevator_cmd_rad, stabilizer_cmd_rad, epr_cmd]."""
        s0, s1, s2 = self._in_setters
        s0(float(u[0]))
        s1(float(u[1]))
        s2(float(u[2]))

    def step(self):
        """Advance one fixed step of 1 / rate_hz seconds."""
        try:
            ok = self._run()
        except Exception as exc:  # JSBSim raises its own BaseError types from C++
            raise PlantFailure(f"JSBSim error at t = {self.time_s:.3f} s: {exc}") from exc
        self._steps += 1
        if not ok:
            raise PlantFailure(f"JSBSim stopped the run at t = {self.time_s:.3f} s")
        if not _isfinite(self._vt_getter()):
            raise PlantFailure(f"non-finite airspeed at t = {self.time_s:.3f} s")

    def outputs(self, out=None):
        """Outputs in OUTPUT_NAMES order (absolute, SI/rad); fills ``out`` when given."""
        if out is None:
            out = np.empty(len(OUTPUT_NAMES))
        # Unrolled over _OUTPUT_PROPERTIES (only vt has a factor): 0.6 us against 1.0 us for a
        # loop over the getters, on a call made every frame.
        q, vt, alpha, theta, gamma, h, elev, stab, epr = self._out_getters
        out[:] = (q(), vt() * M_PER_FT, alpha(), theta(), gamma(), h(), elev(), stab(), epr())
        return out

    def inertial_speed_mps(self):
        """Inertial along-track speed (m/s): the magnitude of the velocity relative to the Earth,
        ``velocities/{u,v,w}-fps`` (JSBSim's body-axis vUVW; the air-relative speed, which the
        turbulence moves, is ``velocities/vt-fps``)."""
        u, v, w = (
            self._fdm["velocities/u-fps"],
            self._fdm["velocities/v-fps"],
            self._fdm["velocities/w-fps"],
        )
        return math.sqrt(u * u + v * v + w * w) * M_PER_FT

    def read_outputs(self, out):
        """:meth:`outputs` into ``out`` that also returns the values as a tuple of floats (the
        loop reads them as floats: this spares it converting ``out`` back)."""
        q, vt, alpha, theta, gamma, h, elev, stab, epr = self._out_getters
        values = (q(), vt() * M_PER_FT, alpha(), theta(), gamma(), h(), elev(), stab(), epr())
        out[:] = values
        return values

    def __getitem__(self, name):
        """Raw JSBSim property value (for diagnostics and tests)."""
        return self._fdm[name]

    def __setitem__(self, name, value):
        self._fdm[name] = value

    # --- limits and fault hooks -----------------------------------------------------------------
    def surface_limits(self, surface):
        """SurfaceLimits(min_rad, max_rad, rate_limit_rad_s, lag_s) of ``surface`` (after
        overrides)."""
        self._check_surface(surface)
        return self._limits[surface]

    def set_effectiveness(self, surface, k):
        """Aerodynamic effectiveness of ``surface`` (1 nominal, 0 <= k < 1 loss): scales its CL, CD,
        Cm terms
        (with the ladder's ``fault_deviation_only``: only the deflection's deviation from trim)."""
        self._check_surface(surface)
        if not 0.0 <= k <= 1.0:
            raise ValueError(f"effectiveness must be in [0, 1], got {k}")
        self._fdm[_EFFECTIVENESS[surface]] = float(k)

    def set_damage(self, fraction):
        """Airframe damage: scales the lift-curve slope, Cm_alpha and Cm_q terms by (1 - fraction)
        (with
        the ladder's ``fault_deviation_only``: only their deviation from trim)."""
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"damage fraction must be in [0, 1), got {fraction}")
        self._fdm["aero/damage-scale"] = 1.0 - float(fraction)

    def set_stuck(self, surface, stuck):
        """Freeze ``surface`` where it is (JSBSim actuator fail_stuck), or release it."""
        self._check_surface(surface)
        value = 1.0 if stuck else 0.0
        self._fdm[f"{_ACTUATOR_NAMES[surface]}/malfunction/fail_stuck"] = value
        # its unlagged twin (the position with no_actuator_lag; flight_control.xml)
        self._fdm[f"{_ACTUATOR_NAMES[surface]}-unlagged/malfunction/fail_stuck"] = value

    @staticmethod
    def _check_surface(surface):
        if surface not in SURFACES:
            raise UnknownSurfaceError(f"unknown surface {surface!r}; expected one of {SURFACES}")

    # --- provenance -----------------------------------------------------------------------------
    def airframe_info(self):
        """Aircraft folder, file hashes, integrators, flaps and actuator figures, for run
        manifests."""
        folder = aircraft_folder(self.aircraft)
        shared = aircraft_folder("b747_ftc")
        return {
            "aircraft": self.aircraft,
            "folder": str(folder.relative_to(PROJECT_ROOT)),
            "files": _file_hashes(folder),
            "shared_files": _file_hashes(shared) if shared != folder else {},
            "jsbsim_version": jsbsim.__version__,
            "rate_hz": self.rate_hz,
            "integrators": {prop: name for prop, (_, name) in INTEGRATORS.items()},
            "flap_deg": FLAP_DEG,
            "gear": "up",
            "fuel": "frozen",
            "latitude_deg": LATITUDE_DEG,
            "trim_mode": "longitudinal (do_trim(0)), pitch trim on the stabilizer",
            "actuators": {s: lim.to_dict() for s, lim in self._limits.items()},
            "epr": {
                "lag_s": self.epr_lag_s,
                "min": act.EPR_MIN,
                "max": act.EPR_MAX,
                "thrust_per_epr_n": act.THRUST_PER_EPR_N,
            },
            "turbulence": self._turbulence,
            **(
                {}
                if self._ladder is None
                else {
                    "ladder": {
                        "switches": dict(self._ladder),
                        "trim_values": self._ladder_trim_values,
                    }
                }
            ),
        }
