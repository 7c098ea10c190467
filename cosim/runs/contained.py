"""A scenario whose controller is user code flies in a forked child process (issue 24, class 1).

User code (a ``python`` class, an ``fmu``, a ``statespace`` nonlinear ``module:function`` system)
can end the process it runs in: ``os._exit(0)``, a segfault in a C extension or an FMU's binary,
``os.kill(os.getpid(), 9)``. In the harness's own process that decided the exit status (``cosim
run`` exited 0 having written nothing). So :func:`fly_scenario` forks: the child assembles the
scenario (the class constructed, the FMU loaded) and flies its three flights, and the parent, which
runs no user code, reads what the child tells it and checks how it ended.

Why a fork: it costs a few milliseconds after the imports (copy-on-write: 5-9 ms for fork, exit and
wait of a ~200 MB harness process on a loaded 2-core machine; ~30 ms a run in all with the pickled
results), the child inherits the scenario, design and caches without pickling them, and Linux has
it. Only user-code kinds pay: the paper's law and the linear state-space kind run no user code
during a flight and fly in the caller's process exactly as before. A Dask worker's task thread
does not fork (a fork from one thread of a many-threaded process is unsafe); there a killed worker
is the scheduler's loss (:mod:`cosim.infra.executors`).

What the parent keeps when the child dies:

- the airframe flight's recorded rows up to the tick the child died in: the child's recorder puts
  that flight's array in an anonymous shared memory file (``memfd``) the parent holds, so the rows
  outlive the child (:func:`cosim.sim.record.Recorder.allocate`);
- the blocks the child reported before flying (trim, design, limits, the controller's description),
  so the run folder is written as any failed run's.

What is lost with the child: the airframe flight's lock-step linear prediction (computed after the
flight), and the twins not yet flown (their columns are NaN, their outcomes say why). A child that
dies before it reported its blocks (in the user's import or constructor, or the FMU's loading) is a
one-line refusal, like a constructor that raises.

Protocol: the child writes length-prefixed pickles to a pipe: ``("blocks", info)``, ``("rows",
layout)``, ``("airframe", Flight)``, ``("twin", (key, trim, Flight))`` when it flew a twin its
caller caches, then ``("done", ScenarioFlight)`` or ``("raised", exc)``. It
ignores SIGINT (the parent takes the Ctrl-C, kills it and is interrupted) and dies with the parent
(``PR_SET_PDEATHSIG``). It always ends by ``os._exit``; the parent then removes any FMU extraction
folder it left (:func:`cosim.controllers.fmu.sweep_dead_extractions`).
"""

import mmap
import os
import pickle
import struct
import sys
import threading
import traceback
from dataclasses import dataclass

import numpy as np

from cosim.infra.errors import ScenarioError
from cosim.infra.outcomes import Outcome, RunStatus
from cosim.sim.flight_table import FlightTable

_LENGTH = struct.Struct("<Q")
#: Who ends a child mid-flight: it runs nothing but the flights and the controller's code.
_WHO = "the controller's code ended it (or the system did: out of memory)"


def applies(scenario):
    """True when ``scenario``'s controller runs user code during its flights and this process can
    contain it (Linux fork and memfd, in the main thread)."""
    spec = scenario.controller
    user = spec.kind in ("python", "fmu") or (
        spec.kind == "statespace" and getattr(spec, "nonlinear", None) is not None
    )
    return (
        user
        and hasattr(os, "fork")
        and hasattr(os, "memfd_create")
        and threading.current_thread() is threading.main_thread()
    )


def fly_scenario(scenario, work, keep_twin=None):
    """Run ``work(notify)`` (the runner's three flights) in a forked child; return its
    :class:`~cosim.runs.runner.ScenarioFlight`, raise what it raised, or, when the child ended
    without either, return the :class:`Lost` record of what it reported.

    ``keep_twin((key, trim, flight))``: called in the parent with a fault-free twin the child flew,
    so the caller's :class:`~cosim.runs.runner.TwinCache` keeps it for the next run.
    """
    _warm(scenario)
    rows_fd = os.memfd_create("cosim-rows", os.MFD_CLOEXEC)
    from cosim.infra import forking, interrupts

    parent = os.getpid()
    pid, read_fd, held = forking.fork_reporting(lambda fd: _child(work, fd, rows_fd, parent))
    try:
        try:
            interrupts.release_sigint(held)  # a Ctrl-C during the fork is raised here
            messages = _read_messages(read_fd)
            status = os.waitpid(pid, 0)[1]
        except BaseException:  # an interrupt: the child goes with it
            forking.reap(pid, kill=True)
            raise
        finally:
            os.close(read_fd)
        _sweep_extractions(scenario)
        if keep_twin is not None and "twin" in messages:
            keep_twin(messages["twin"])
        if "done" in messages:
            return messages["done"]
        if "raised" in messages:
            raise messages["raised"]
        return _lost(scenario, messages, rows_fd, _how(status))
    finally:
        os.close(rows_fd)


def _warm(scenario):
    """Import the harness's flight code here, once per process, so a child does not import it
    again for every run of a campaign's or a night's worker (its imports would die with it). The
    user's own module is imported in the child only: its import-time code is contained too."""
    import importlib

    from cosim.runs.assemble import import_flight_code

    import_flight_code()
    if scenario.controller.kind == "fmu":
        importlib.import_module("cosim.controllers.fmu")
    if scenario.controller.kind == "statespace":
        importlib.import_module("scipy.integrate")


# ----------------------------------------------------------------------------------------------
# the child


def _child(work, fd, rows_fd, parent):
    """Fly in the child and report; always ``os._exit``, so nothing of the parent's runs here."""
    try:
        from cosim.infra import interrupts
        from cosim.infra.parallel import _die_with_parent
        from cosim.sim import record

        _die_with_parent(parent, True)  # forked from the main thread (see applies)
        interrupts.install_worker()  # the parent's deferred SIGINT handler replaced: ignored
        record.shared_rows = _SharedRows(rows_fd, lambda layout: _send(fd, ("rows", layout)))
        result = work(lambda kind, value: _send(fd, (kind, value)))
        _send(fd, ("done", result))
    except BaseException as exc:  # everything goes back to the parent, which decides
        _send_raised(fd, exc)
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except BaseException:
                pass
        os._exit(0)


def _send(fd, message):
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_LENGTH.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


def _send_raised(fd, exc):
    """Send ``exc`` with the child's traceback as a note; one that cannot be pickled as a
    RuntimeError with its words."""
    text = "".join(traceback.format_exception(exc))
    try:
        exc.add_note(f"raised in the run's child process:\n{text}")
        _send(fd, ("raised", exc))
    except Exception:
        _send(fd, ("raised", RuntimeError(f"{type(exc).__name__}: {exc}\n{text}")))


class _SharedRows:
    """The recorder's array of the child's first flight (the airframe's) in the memfd the parent
    holds; later flights record privately (``cosim.sim.record.shared_rows`` is reset)."""

    def __init__(self, fd, announce):
        self.fd, self.announce = fd, announce

    def __call__(self, recorder):
        from cosim.sim import record

        record.shared_rows = None
        shape = (recorder.n_rows, len(recorder.columns))
        size = max(8, 8 * shape[0] * shape[1])
        os.ftruncate(self.fd, size)
        data = np.ndarray(shape, dtype=float, buffer=mmap.mmap(self.fd, size))
        data.fill(np.nan)
        self.announce(
            {
                "shape": shape,
                "columns": list(recorder.columns),
                "bool": sorted(recorder.bool_columns),
                "internal": sorted(recorder.internal_columns),
            }
        )
        return data


# ----------------------------------------------------------------------------------------------
# the parent


def _read_messages(fd):
    """Every complete message the child sent, by kind (a message cut by its death is dropped)."""
    from cosim.infra.forking import read_to_end

    data, at, messages = read_to_end(fd), 0, {}
    while at + _LENGTH.size <= len(data):
        (n,) = _LENGTH.unpack_from(data, at)
        if at + _LENGTH.size + n > len(data):
            break
        payload = data[at + _LENGTH.size : at + _LENGTH.size + n]
        at += _LENGTH.size + n
        try:
            kind, value = pickle.loads(payload)
        except Exception as exc:  # e.g. an exception class only the child had imported
            kind, value = "raised", RuntimeError(f"the run's child sent what cannot be read: {exc}")
        messages[kind] = value
    return messages


def _how(status):
    """The child's end in words from its wait status."""
    from cosim.infra.parallel import exit_words

    return exit_words(-os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status))


def _sweep_extractions(scenario):
    """An FMU run's extraction folders of dead processes (the child's) removed: no debris."""
    if scenario.controller.kind == "fmu":
        from cosim.controllers.fmu import sweep_dead_extractions

        sweep_dead_extractions()


@dataclass(frozen=True)
class Lost:
    """What a child that ended mid-run left its parent (the runner writes it as a failed run).

    Attributes
    ----------
    info : dict
        The airframe flight's blocks as the child reported them (:func:`blocks_info`).
    table : cosim.sim.flight_table.FlightTable
        The airframe flight's table: the whole flight when it had ended (then the twins were being
        flown), else the rows recorded before the child died, its ``linear.*`` columns NaN.
    outcome : Outcome
        The run's: failed, with why.
    how : str
        How the child ended (``exit status 0``, ``killed by SIGSEGV``).
    """

    info: dict
    table: object
    outcome: Outcome
    how: str


def _lost(scenario, messages, rows_fd, how):
    """The :class:`Lost` record of a child that ended mid-run; a ScenarioError when it ended
    before it reported its blocks (in the user's import or constructor: nothing flew)."""
    info = messages.get("blocks")
    if info is None:
        raise ScenarioError(
            scenario.source,
            "controller",
            f"the process loading it ended ({how}) before anything flew: the controller's code "
            "(its import, constructor or FMU) ended it; nothing was written",
        )
    airframe = messages.get("airframe")
    if airframe is not None:
        data = airframe.data
        table = FlightTable.from_columns({c: np.array(data[c]) for c in data.columns})
        stop = airframe.stop_time_s
        reason = (
            f"the airframe flight flew to t = {stop:.3f} s ({airframe.status.value}); then the "
            f"process flying the twins ended ({how}): {_WHO}"
        )
    else:
        table = _rows_table(info, messages.get("rows"), rows_fd)
        n = len(table)
        stop = float(table["time_s"][-1]) if n else 0.0
        reason = (
            f"the process flying it ended ({how}) during the tick at t = "
            f"{n / info['ctrl_rate_hz']:.3f} s: {_WHO}; the {n} rows "
            "before are kept, its lock-step linear prediction is lost with the process"
        )
    return Lost(info=info, table=table, outcome=Outcome(RunStatus.FAILED, reason, stop), how=how)


def blocks_info(plan, blocks):
    """What the parent needs of the airframe flight's blocks to write a failed run (picklable)."""
    from cosim.controllers.kinds import describe
    from cosim.sim.loop import measured_of

    sc = plan.scenario
    return {
        "trim": blocks.trim,
        "design_json": plan.design.json,
        "design_source": plan.design.source,
        "airframe_info": blocks.airframe_info,
        "linear_info": blocks.linear.airframe_info(),
        "surface_limits": blocks.surface_limits,
        "controller": describe(blocks.controller, sc.controller),
        "reference": np.asarray(plan.reference, dtype=float),
        "ctrl_rate_hz": plan.ctrl_rate_hz,
        "ratio": sc.timing.plant_steps_per_control,
        "plant_rate_hz": sc.timing.plant_rate_hz,
        "measured": list(measured_of(plan.controller.input_names)),
    }


def _rows_table(info, layout, rows_fd):
    """The rows the child's airframe flight recorded before it died, as the flight's table would
    have them (time, reference, the recorded groups, the aliases of unrecorded ones), the
    lock-step ``linear.*`` columns NaN."""
    from cosim.config.names import COMMAND_COLUMNS, LINEAR_NAMES

    columns = [] if layout is None else layout["columns"]
    data = np.empty((0, len(columns)))
    if layout is not None and os.fstat(rows_fd).st_size >= 8 * np.prod(layout["shape"]) > 0:
        with mmap.mmap(rows_fd, 0, prot=mmap.PROT_READ) as mm:
            shared = np.ndarray(layout["shape"], dtype=float, buffer=mm)
            written = ~np.isnan(shared).all(axis=1)  # a recorded row has its plant outputs
            n = len(written) if written.all() else int(np.argmin(written))
            data = shared[:n].copy()
    n = len(data)
    out = {
        "time_s": np.arange(n) * info["ratio"] / info["plant_rate_hz"],  # as the loop's
        "ref.fpa_rad": info["reference"][:n],
    }
    internal = set(layout["internal"] if layout else ())
    bools = set(layout["bool"] if layout else ())
    recorded = {name: data[:, i] for i, name in enumerate(columns) if name not in internal}
    for name in info["measured"]:  # noise-free: meas.* is plant.*
        recorded.setdefault(f"meas.{name}", recorded.get(f"plant.{name}", np.full(n, np.nan)))
    for name in COMMAND_COLUMNS:  # fault-free: cmd.* is ctrl.*
        recorded.setdefault(f"cmd.{name}", recorded.get(f"ctrl.{name}", np.full(n, np.nan)))
    for prefix in ("plant.", "meas.", "filt.", "cmd.", "ctrl.", "fault."):
        for name, values in recorded.items():
            if name.startswith(prefix):
                out[name] = values > 0.5 if name in bools else values
    for name in LINEAR_NAMES:
        out[f"linear.{name}"] = np.full(n, np.nan)
    return FlightTable.from_columns(out)
