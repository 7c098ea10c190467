"""Fault hooks, between the controller and the plant.

``FaultHooks.apply`` runs once per controller step. A fault is *pending* until its onset, *active*
from the first step at or after ``start_s``, and *released* at the first step at or after ``end_s``:

- ``jam``: at onset ``plant.set_stuck(surface, True)`` freezes the surface where it is. With
  ``position_deg`` the surface is first commanded there (at its actuator's rate), and stuck once it
  is within ``JAM_REACHED_TOL_RAD``.
- ``runaway``: from the surface's position at onset the command ramps at ``rate_deg_s`` toward the
  target (``target_deg``, or the ``stop``'s position limit) and stays there. The actuator's own rate
  limit still applies downstream.
- ``hardover``: the command goes to the stop at once, so the surface moves at its full actuator
  rate.
- ``loss_of_effectiveness``: ``plant.set_effectiveness(surface, k)`` (aerodynamic, not command
  scaling).
- ``airframe_damage``: ``plant.set_damage(fraction)`` (0.1 = the paper's A^delta, Section 4).

At release the surface is unstuck, the effectiveness set back to 1, the damage to 0, and the
commands go back to the controller. Positions are absolute surface angles. Pure numpy; the plant is
reached only through its fault hooks and ``surface_limits``.
"""

from __future__ import annotations

import numpy as np

from cosim.infra.errors import ScenarioError
from cosim.infra.units import (
    DEG_PER_RAD,
    RAD_PER_DEG,
)  # onset: first t >= start_s - eps
from cosim.infra.units import TIME_EPS_S as _TIME_EPS_S

#: Index of each surface in the plant's command vector (COMMAND_NAMES order) and in ``positions``.
_INPUT_INDEX = {"elevator": 0, "stabilizer": 1}

JAM_REACHED_TOL_RAD = 0.01 * RAD_PER_DEG  # 0.01 deg: far below any effect on the flight, and a
# first-order lag of 0.05 s gets there within ~0.3 s
_LIMIT_TOL_RAD = 1e-9

_PENDING, _ACTIVE, _RELEASED = 0, 1, 2
_COMMAND_KINDS = ("jam", "runaway", "hardover")


class _Fault:
    """Run-time state of one fault (the spec is immutable; this is the block's state)."""

    __slots__ = (
        "spec",
        "phase",
        "index",
        "overrides",
        "target_rad",
        "start_rad",
        "onset_s",
        "rate_rad_s",
        "stuck",
        "held_rad",
    )

    def __init__(self, spec):
        self.spec = spec
        self.phase = _PENDING
        self.index = _INPUT_INDEX.get(spec.surface)
        self.overrides = False  # does it currently override the command?
        self.target_rad = None  # resolved at validate() or onset
        self.start_rad = 0.0
        self.onset_s = 0.0
        self.rate_rad_s = 0.0 if spec.rate_deg_s is None else spec.rate_deg_s * RAD_PER_DEG
        self.stuck = False
        self.held_rad = None  # the command once it no longer changes (see _command)


class FaultHooks:
    """The scenario's faults as one block between controller and plant.

    Parameters
    ----------
    faults : sequence of cosim.config.scenario.FaultSpec, or a Scenario
        The faults (a Scenario gives its faults and its file name for error messages).
    source : str, optional
        The scenario file, for error messages; by default the file the specs were loaded from.
    """

    def __init__(self, faults, source=None):
        if hasattr(faults, "faults"):
            source = faults.source if source is None else source
            faults = faults.faults
        faults = tuple(faults)
        if source is None:
            source = next((f.source for f in faults if getattr(f, "source", "")), "scenario")
        self.source = str(source)
        self._faults = tuple(_Fault(spec) for spec in faults)
        self._u = np.zeros(3)
        self._validated = False
        # What apply() needs between phase changes, kept up to date by _plan(): before
        # _quiet_until_s no fault can start or end, so a step only has to recompute the commands of
        # the faults in _overriding (usually none) and report _active.
        self._quiet_until_s = -np.inf
        self._overriding = ()
        self._active = False
        self._plan()

    def __len__(self):
        return len(self._faults)

    def validate(self, plant):
        """Refuse, before the run, any fault the plant cannot apply.

        Raises
        ------
        ScenarioError
            A surface the plant does not have, a position or target outside the surface's limits,
            or a plant without the hook the fault needs.
        """
        for f in self._faults:
            spec = f.spec
            where = f"faults[{spec.index}]"
            hook = {
                "jam": "set_stuck",
                "loss_of_effectiveness": "set_effectiveness",
                "airframe_damage": "set_damage",
            }.get(spec.kind)
            if hook is not None and not callable(getattr(plant, hook, None)):
                raise ScenarioError(
                    self.source,
                    f"{where}.kind",
                    f"the plant ({type(plant).__name__}) cannot apply a {spec.kind!r} fault (no "
                    f"{hook})",
                )
            if spec.surface is None:
                continue
            try:
                limits = plant.surface_limits(spec.surface)
            except (KeyError, ValueError) as exc:
                raise ScenarioError(
                    self.source,
                    f"{where}.surface",
                    f"the plant has no surface {spec.surface!r} ({exc})",
                ) from None
            for name in ("position_deg", "target_deg"):
                value = getattr(spec, name)
                if value is None:
                    continue
                rad = value * RAD_PER_DEG
                if not limits.min_rad - _LIMIT_TOL_RAD <= rad <= limits.max_rad + _LIMIT_TOL_RAD:
                    raise ScenarioError(
                        self.source,
                        f"{where}.{name}",
                        f"{value:g} deg is outside the {spec.surface}'s limits "
                        f"[{limits.min_rad * DEG_PER_RAD:.4g}, "
                        f"{limits.max_rad * DEG_PER_RAD:.4g}] deg",
                    )
            f.target_rad = _target_rad(spec, limits)
        self._validated = True

    def apply(self, t_s, u_cmd, positions, plant, out=None):
        """One controller step of the fault hooks.

        Parameters
        ----------
        t_s : float
            Time of this controller step, s.
        u_cmd : ndarray (3,)
            The controller's absolute commands [elevator_rad, stabilizer_rad, epr].
        positions : ndarray (2,)
            The surfaces' absolute positions now, [elevator_rad, stabilizer_rad].
        plant : Plant
            Receives ``set_stuck`` / ``set_effectiveness`` / ``set_damage`` at onset and release.
        out : ndarray (3,), optional
            Where to write the commands to send, on every step (overridden or not).

        Returns
        -------
        (u_out, active) : ndarray (3,), bool
            The commands to send and whether any fault is active. ``u_out`` is ``out`` when given;
            otherwise ``u_cmd`` itself when no fault overrides it, else an internal buffer reused
            every step (copy it to keep it).
        """
        if t_s < self._quiet_until_s:  # no onset or release now (see _plan)
            if not self._overriding:
                if out is None:
                    return u_cmd, self._active
                out[:] = u_cmd
                return out, self._active
            if out is None:
                out = self._u
            out[:] = u_cmd
            for f in self._overriding:
                held = f.held_rad
                out[f.index] = self._command(f, t_s, positions, plant) if held is None else held
            return out, True
        buffer = self._u if out is None else out
        sent = u_cmd
        active = False
        for f in self._faults:
            if f.phase == _RELEASED:
                continue
            if f.phase == _PENDING:
                if t_s < f.spec.start_s - _TIME_EPS_S:
                    continue
                self._onset(f, t_s, positions, plant)
            if f.spec.end_s is not None and t_s >= f.spec.end_s - _TIME_EPS_S:
                self._release(f, plant)
                continue
            active = True
            if f.overrides:
                if sent is u_cmd:
                    sent = buffer
                    sent[:] = u_cmd
                sent[f.index] = self._command(f, t_s, positions, plant)
        if out is not None and sent is u_cmd:
            out[:] = u_cmd
            sent = out
        self._plan()
        return sent, active

    def _plan(self):
        """The time of the next onset or release, the faults overriding commands until then, and
        whether any fault is active (the steps before that time take apply()'s short path)."""
        quiet = np.inf
        overriding = []
        for f in self._faults:
            if f.phase == _PENDING:
                quiet = min(quiet, f.spec.start_s - _TIME_EPS_S)
            elif f.phase == _ACTIVE:
                if f.spec.end_s is not None:
                    quiet = min(quiet, f.spec.end_s - _TIME_EPS_S)
                if f.overrides:
                    overriding.append(f)
        self._quiet_until_s = float(quiet)
        self._overriding = tuple(overriding)
        self._active = any(f.phase == _ACTIVE for f in self._faults)

    # -- onset, command, release ---------------------------------------------------------------

    def _onset(self, f, t_s, positions, plant):
        spec = f.spec
        f.phase = _ACTIVE
        f.onset_s = t_s
        if (
            spec.surface is not None
            and f.target_rad is None
            and spec.kind in ("runaway", "hardover", "jam")
        ):
            f.target_rad = _target_rad(spec, plant.surface_limits(spec.surface))
        if spec.kind == "jam":
            if spec.position_deg is None:
                plant.set_stuck(spec.surface, True)
                f.stuck = True
            else:
                f.overrides = True
        elif spec.kind in ("runaway", "hardover"):
            f.start_rad = float(positions[f.index])
            f.overrides = True
        elif spec.kind == "loss_of_effectiveness":
            plant.set_effectiveness(spec.surface, spec.effectiveness)
        elif spec.kind == "airframe_damage":
            plant.set_damage(spec.damage_fraction)

    def _command(self, f, t_s, positions, plant):
        # Once a command stops changing it is kept in f.held_rad (steps come in time order): a
        # runaway that has reached its target stays there, a hardover is the stop from onset, a
        # jam commands its position once stuck.
        kind = f.spec.kind
        if kind == "runaway":
            travel = f.rate_rad_s * (t_s - f.onset_s)
            if f.target_rad >= f.start_rad:
                cmd = min(f.start_rad + travel, f.target_rad)
            else:
                cmd = max(f.start_rad - travel, f.target_rad)
            if cmd == f.target_rad:
                f.held_rad = cmd
            return cmd
        if (
            kind == "jam"
            and not f.stuck
            and abs(positions[f.index] - f.target_rad) <= JAM_REACHED_TOL_RAD
        ):
            plant.set_stuck(f.spec.surface, True)
            f.stuck = True
        if kind == "hardover" or f.stuck:
            f.held_rad = f.target_rad
        return f.target_rad  # hardover: the stop; jam: the jam position

    def _release(self, f, plant):
        spec = f.spec
        f.phase = _RELEASED
        f.overrides = False
        f.held_rad = None
        if f.stuck:
            plant.set_stuck(spec.surface, False)
            f.stuck = False
        if spec.kind == "loss_of_effectiveness":
            plant.set_effectiveness(spec.surface, 1.0)
        elif spec.kind == "airframe_damage":
            plant.set_damage(0.0)


def _target_rad(spec, limits):
    """The absolute position a command fault drives its surface to (rad), or None."""
    if spec.kind == "jam":
        return None if spec.position_deg is None else spec.position_deg * RAD_PER_DEG
    if spec.kind in ("runaway", "hardover"):
        if spec.target_deg is not None:
            return spec.target_deg * RAD_PER_DEG
        return limits.max_rad if spec.stop == "max" else limits.min_rad
    return None
