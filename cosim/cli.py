"""Command line: ``python -m cosim <command>``.

Parses arguments and delegates; each command lives in ``cosim/commands/<name>.py`` and exposes
``add_arguments(parser)`` and ``main(args) -> int`` (a hyphen in a command's name is an underscore
in its module's: ``export-fmu`` is ``export_fmu.py``). Nothing heavy is imported until a command
runs.
"""

import argparse
import importlib
import importlib.util
import os
import sys

from cosim.infra.errors import CommandFailure, InputError

#: name -> one-line help. The module ``cosim.commands.<name>`` implements it.
COMMANDS = {
    "design": "synthesize the FTC gains on the design model (a design artifact, JSON), or the LQR "
    "baseline (--law lqr, TOML)",
    "trim": "trim the JSBSim airframe at the design point and print the trim state",
    "linearize": "linearize the JSBSim airframe at trim and compare with the paper's model",
    "run": "fly one scenario (TOML) and write a run folder",
    "explain": "fly a finished run's assumption ladder: which linearization assumption the gap "
    "comes from",
    "nightly": "run every scenario, judge against thresholds and baseline, write an index",
    "baseline": "manage the accepted nightly baseline",
    "campaign": "run a sweep or Monte Carlo campaign on local cores or a Dask cluster",
    "bench": "measure the harness's speed against bare JSBSim",
    "schema": "print the JSON Schema of the scenario or campaign file (for editors)",
    "export-fmu": "package the paper's controller, its design baked in, as an FMI 2.0 "
    "co-simulation FMU",
}


#: Options naming a path a command writes (or reads while user code runs): made absolute before
#: the command runs, so nothing it runs (a user's controller that changes the working directory)
#: moves where the outputs land.
PATH_OPTIONS = ("out", "json", "history", "baseline_root", "run_dir", "junit")


def _absolute_paths(args):
    for name in PATH_OPTIONS:
        value = getattr(args, name, None)
        if isinstance(value, (str, os.PathLike)) and os.fspath(value):
            absolute = os.path.abspath(value)
            setattr(
                args, name, type(value)(absolute) if isinstance(value, os.PathLike) else absolute
            )


def _module_name(name):
    return f"cosim.commands.{name.replace('-', '_')}"


def _command_module(name):
    return importlib.import_module(_module_name(name))


def build_parser(available=None):
    """The argument parser with one subparser per available command."""
    parser = argparse.ArgumentParser(
        prog="python -m cosim",
        description="cosim: fault-tolerant flight control co-simulation harness",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        if available is not None and name not in available:
            continue
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        if available is not None:
            _command_module(name).add_arguments(sub_parser)
    return parser


def _available_commands():
    found = []
    for name in COMMANDS:
        if importlib.util.find_spec(_module_name(name)) is not None:
            found.append(name)
    return found


def _one_line(exc):
    """The error's message on one line (a reason quoted from a library may span several)."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())


def main(argv=None):
    """Entry point. Returns the process exit status (0 ok, 1 failed check, 2 bad input)."""
    argv = sys.argv[1:] if argv is None else argv
    available = _available_commands()
    parser = build_parser(available)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    _absolute_paths(args)
    from cosim.infra import interrupts

    interrupts.install()
    stdout, sys.stdout = sys.stdout, _GuardedStdout(sys.stdout)
    try:
        status = int(_command_module(args.command).main(args) or 0)
        sys.stdout.flush()  # here, so a full disk is reported below, not at the interpreter's exit
        return status
    except InputError as exc:  # TrimError included: the airframe cannot fly that input
        print(f"{type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 2
    except CommandFailure as exc:
        print(f"failed: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        if interrupts.signalled(exc):
            print("interrupted", file=sys.stderr)
            return 130
        print(
            "failed: KeyboardInterrupt raised by code the command ran (a user's controller?), "
            "not by a signal",
            file=sys.stderr,
        )
        return 1
    except SystemExit as exc:
        # No command exits through SystemExit: it is a user's code calling sys.exit(), which must
        # not decide the harness's exit status.
        print(
            f"failed: code the command ran (a user's controller?) called sys.exit({exc.code!r})",
            file=sys.stderr,
        )
        return 1
    except BrokenPipeError:
        # A closed pipe met outside the guard below (which goes on, output dropped): what the
        # reader wanted it has. Point stdout at /dev/null so the final flush does not raise again.
        _stdout_to_devnull()
        return 0
    except StdoutError as exc:
        # Standard output cannot be written (``> /dev/full``, an I/O error): what was asked for is
        # lost. Point stdout at /dev/null so the interpreter's final flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print(f"standard output cannot be written: {exc}; the output is lost", file=sys.stderr)
        return 2
    finally:
        sys.stdout = stdout


class StdoutError(Exception):
    """A write to standard output failed (not a closed pipe: that is :class:`BrokenPipeError`)."""


def _stdout_to_devnull():
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.__stdout__.fileno())
    os.close(devnull)


class _GuardedStdout:
    """Standard output whose write and flush failures are :class:`StdoutError`, so they are told
    apart from a command's other OSErrors.

    A reader that closes the pipe (``cosim run x.toml | head -1``) takes what it read; the command
    goes on to its end with the rest of its output dropped, so its exit status is still its verdict
    (a failed run piped into ``head`` once exited 0)."""

    def __init__(self, stream):
        self._stream = stream

    def _guard(self, method, *args):
        try:
            return method(*args)
        except BrokenPipeError:
            _stdout_to_devnull()
            return method(*args)  # into the null device now: the reader has gone
        except OSError as exc:
            raise StdoutError(exc.strerror or str(exc)) from None

    def write(self, text):
        return self._guard(self._stream.write, text)

    def flush(self):
        return self._guard(self._stream.flush)

    def __getattr__(self, name):
        return getattr(self._stream, name)
