"""``kind = "statespace"``: a linear (or python-control nonlinear) controller sampled at the
controller rate.

A continuous system ``x' = A x + B u, y = C x + D u`` is sampled exactly by a zero-order hold on
its inputs at the controller period (:func:`cosim.infra.discretize.zoh`); a discrete one must have
that period. The signal convention's offsets (:mod:`cosim.controllers.signals`) and the order of
the commands are folded into one matrix at construction, so a step is one matrix-vector product:
``[y (3, COMMAND_NAMES order), x_next] = M [x, inputs (absolute), 1]``, the commands ``y`` held over
the next period (``u_k`` with no delay through ``D``).
"""

from dataclasses import dataclass

import numpy as np

from cosim.config.names import COMMAND_COLUMNS
from cosim.controllers.protocol import COMMAND_NAMES
from cosim.controllers.signals import DeviationController, command_offsets, input_offsets
from cosim.infra.discretize import zoh
from cosim.infra.errors import ControllerFailure


@dataclass(frozen=True, eq=False)
class StateSpaceController:
    """A sampled linear controller (parameters only; one flight's state is its context).

    Build it with :meth:`from_spec`. ``M`` maps ``[x (nx), inputs (m), 1]`` to ``[commands (3),
    x_next (nx)]``, absolute commands from absolute inputs.
    """

    rate_hz: int
    input_names: tuple
    M: np.ndarray
    nx: int
    x0: np.ndarray
    diagnostic_names: tuple = ()

    @classmethod
    def from_matrices(
        cls,
        A,
        B,
        C,
        D,
        *,
        dt_s,
        rate_hz,
        input_names,
        output_names,
        trim=None,
        signals="deviation",
        x0=None,
    ):
        """Sample ``(A, B, C, D)`` at ``rate_hz`` (``dt_s`` None: continuous, else discrete with
        that period, which must be ``1/rate_hz``). ``output_names`` are the commands in the order of
        C's rows; ``signals = "deviation"`` (the system's inputs and outputs are deviations from
        ``trim``) or ``"absolute"``."""
        A, B, C, D = (np.asarray(v, dtype=float) for v in (A, B, C, D))
        nx, m = int(round(np.sqrt(A.size))), len(input_names)  # A is nx x nx (0 x 0: a static gain)
        A, B, C, D = A.reshape(nx, nx), B.reshape(nx, m), C.reshape(3, nx), D.reshape(3, m)
        period = 1.0 / int(rate_hz)
        if dt_s is None:
            Phi, Gam = zoh(A, B, period) if nx else (A, B)
        else:
            if not np.isclose(dt_s, period, rtol=1e-9, atol=0.0):
                raise ValueError(
                    f"discrete system dt {dt_s} s is not the controller period {period} s"
                )
            Phi, Gam = A, B
        order = [list(output_names).index(name) for name in COMMAND_NAMES]
        C, D = C[order], D[order]
        if signals == "deviation":
            if trim is None:
                raise ValueError("a deviation-signal controller needs the trim")
            x_off, u_off = input_offsets(input_names, trim), command_offsets(trim)
        else:
            x_off, u_off = np.zeros(m), np.zeros(3)
        M = np.zeros((3 + nx, nx + m + 1))
        M[:3, :nx], M[:3, nx : nx + m] = C, D
        M[:3, -1] = u_off - D @ x_off
        M[3:, :nx], M[3:, nx : nx + m] = Phi, Gam
        M[3:, -1] = -Gam @ x_off
        M.setflags(write=False)
        x0 = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float).reshape(nx)
        return cls(rate_hz=int(rate_hz), input_names=tuple(input_names), M=M, nx=nx, x0=x0)

    @classmethod
    def from_spec(cls, spec, trim, rate_hz):
        """The controller of a :class:`cosim.config.controller_specs.StateSpaceSpec`."""
        if spec.nonlinear is not None:
            return NonlinearController.from_spec(spec, trim, rate_hz)
        return cls.from_matrices(
            spec.A,
            spec.B,
            spec.C,
            spec.D,
            dt_s=spec.dt_s,
            rate_hz=rate_hz,
            input_names=spec.inputs,
            output_names=spec.outputs,
            trim=trim,
            signals=spec.signals,
            x0=spec.x0,
        )

    def new_context(self, inputs0):
        """A fresh flight at the initial state ``x0`` (tick 0's inputs enter its first step)."""
        return self.flight_context(inputs0)

    # -- the loop's zero-copy path (cosim.controllers.protocol.ZeroCopyController) ----------------
    lead = 0
    recorded_attributes = ()
    derived_ctrl_names = ()

    @property
    def record_groups(self):
        """The result ``[commands, x_next]`` as the loop records it (the state as a working
        column)."""
        return (
            ("ctrl", COMMAND_COLUMNS, False),
            ("ss_next", tuple(f"x{i}" for i in range(self.nx)), True),
        )

    @property
    def result_size(self):
        return 3 + self.nx

    def flight_context(self, inputs0=None, result=None):
        """A fresh flight whose steps write ``[commands, x_next]`` into ``result`` (default: a new
        array; the loop passes a view of its recording row)."""
        return _Context(self, result)

    def stepper(self, context):
        """``step(*inputs) -> commands`` (absolute, as floats) advancing ``context`` in place."""
        w, res, nx, m, dot = context.w, context.res, context.nx, context.m, context.dot
        w_in, w_x, res_x, res_u = w[nx : nx + m], w[:nx], res[3:], res[:3]

        def step(*inputs):
            w_in[:] = inputs
            dot(w, res)
            w_x[:] = res_x
            return res_u.tolist()

        return step

    def table_columns(self, context, column, trim):
        """Nothing derived: the commands are the whole record."""
        return {}, {}


class _Context:
    """One flight: ``w = [x, inputs, 1]`` and the result ``[commands, x_next]``."""

    __slots__ = ("w", "res", "nx", "m", "dot")

    def __init__(self, ctrl, result=None):
        nx, m = ctrl.nx, len(ctrl.input_names)
        self.w = np.zeros(nx + m + 1)
        self.w[:nx] = ctrl.x0
        self.w[-1] = 1.0
        self.res = np.empty(3 + nx) if result is None else result
        self.nx, self.m, self.dot = nx, m, ctrl.M.dot

    def step(self, t_s, inputs):
        w, res, nx = self.w, self.res, self.nx
        w[nx : nx + self.m] = inputs
        self.dot(w, res)
        w[:nx] = res[3:]
        return res[:3].tolist()

    def close(self):
        """Nothing to release."""


@dataclass(frozen=True, eq=False)
class NonlinearController:
    """A python-control ``NonlinearIOSystem`` (from ``system = "module:function"``), in its own
    convention, stepped with its inputs held over each period: a discrete system by its update
    function, a continuous one integrated by scipy's RK45 (rtol 1e-8, atol 1e-10) in at most
    :data:`MAX_RK45_STEPS_PER_TICK` steps per period. Whatever the user's system raises, a failed
    integration, or a period that needs more steps ends the flight as "failed", its data kept."""

    rate_hz: int
    input_names: tuple
    system: object
    order: tuple
    x0: np.ndarray
    diagnostic_names: tuple = ()
    ref: str = "the nonlinear system"  # its module:function, for failure reasons

    @classmethod
    def from_spec(cls, spec, trim, rate_hz):
        from cosim.config.controller_specs import loaded_system

        # The system the scenario's load returned (its function is not called a second time).
        system = loaded_system(spec.nonlinear, spec.source_dir)
        order = tuple(list(spec.outputs).index(name) for name in COMMAND_NAMES)
        inner = cls(
            rate_hz=int(rate_hz),
            input_names=tuple(spec.inputs),
            system=system,
            order=order,
            x0=np.asarray(spec.x0, dtype=float),
            ref=spec.nonlinear,
        )
        return DeviationController(inner, trim) if spec.signals == "deviation" else inner

    def new_context(self, inputs0):
        return _NonlinearContext(self)


class _NonlinearContext:
    """One flight of a user's nonlinear system. Whatever its update or output function raises,
    an output or next state of the wrong length or not of real numbers, a failed integration and
    a period past the step limit are a :class:`~cosim.infra.errors.ControllerFailure`: the flight
    fails with its data kept."""

    __slots__ = ("ctrl", "x", "dt", "name")

    def __init__(self, ctrl):
        self.ctrl, self.x, self.dt = ctrl, ctrl.x0.copy(), 1.0 / ctrl.rate_hz
        self.name = ctrl.ref

    def step(self, t_s, inputs):
        sys_, u, x = self.ctrl.system, np.asarray(inputs, dtype=float), self.x
        try:
            y = _vector(lambda: sys_.output(t_s, x, u), 3, "output")
            if sys_.isdtime(strict=True):
                self.x = _vector(lambda: sys_.dynamics(t_s, x, u), x.size, "update")
            elif x.size:
                self.x = _vector(
                    lambda: _integrate(lambda t, xx: sys_.dynamics(t, xx, u), t_s, self.dt, x),
                    x.size,
                    "update",
                )
        except ControllerFailure as exc:
            raise ControllerFailure(f"system {self.name}: {exc}") from None
        return [float(y[i]) for i in self.ctrl.order]

    def close(self):
        """Nothing to release."""


#: The most RK45 steps one controller period may take. RK45 is explicit: a mode of rate lambda
#: needs steps h <~ 3.3 / |lambda| (its stability bound on the real axis). Measured at 120 Hz,
#: rtol 1e-8, on x' = -lambda x + u: lambda = 1 takes 1 step, 1e3 62, 1e5 326, 1e6 2591, at
#: ~0.1-0.2 ms a step; so this limit admits modes up to ~4e5 rad/s and bounds a period's cost at
#: ~0.2 s. Past it (x' = -1e9 x: ~2.4e6 steps per period, a 2 s flight not done after 40 s) the
#: flight fails at once with the reason: a system that stiff is to be given discrete, sampled at
#: the controller period. A count, not a wall time, so the verdict does not depend on the
#: machine's load.
MAX_RK45_STEPS_PER_TICK = 1000


def _integrate(fun, t0, dt, x):
    """``x`` after ``dt`` s of ``x' = fun(t, x)`` from ``t0`` by scipy's RK45 (rtol 1e-8, atol
    1e-10): the steps :func:`scipy.integrate.solve_ivp` takes, bounded in number.

    Raises
    ------
    ControllerFailure
        The integrator failed, or the period needed more than MAX_RK45_STEPS_PER_TICK steps.
    """
    from scipy.integrate import RK45

    solver = RK45(fun, float(t0), x, float(t0 + dt), rtol=1e-8, atol=1e-10)
    steps = 0
    while solver.status == "running":
        if steps == MAX_RK45_STEPS_PER_TICK:
            raise ControllerFailure(
                f"RK45 took {steps} steps, the limit per controller period, and reached only "
                f"t = {solver.t:.6g} s of [{t0:.6g}, {t0 + dt:.6g}] s (step {solver.h_abs:.3g} s): "
                "too stiff for an explicit integrator; give it as a discrete system sampled at "
                "the controller period"
            )
        message = solver.step()
        steps += 1
    if solver.status == "failed":
        raise ControllerFailure(f"RK45 failed at t = {solver.t:.6g} s: {message}")
    return solver.y


def _vector(call, size, what):
    """``call()`` (a user's system function) as a float vector of ``size`` entries."""
    try:
        value = np.asarray(call(), dtype=float).reshape(-1)
    except ControllerFailure:  # the integration's own reasons (step limit, failure)
        raise
    except Exception as exc:  # a user's function
        raise ControllerFailure(
            f"the system's {what} function raised {type(exc).__name__}: {exc}"
        ) from None
    if value.size != size:
        raise ControllerFailure(
            f"the system's {what} function returned {value.size} values, not {size}"
        )
    return value
