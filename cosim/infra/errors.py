"""Typed errors for bad input. The CLI prints them as one line and exits with status 2."""

import json
import os
import stat


class InputError(ValueError):
    """Bad user input: names the file, the key and the reason.

    Parameters
    ----------
    source : str
        The file (or other source) the bad value came from.
    key : str
        The dotted key inside it, e.g. ``faults[0].rate_deg_s``; may be empty.
    reason : str
        What is wrong, in words a user can act on.
    """

    def __init__(self, source, key, reason):
        self.source, self.key, self.reason = str(source), str(key), str(reason)
        super().__init__(": ".join(part for part in (self.source, self.key, self.reason) if part))

    def __reduce__(self):
        # Rebuilt from its parts when pickled (errors raised in worker processes).
        return type(self), (self.source, self.key, self.reason)


class ScenarioError(InputError):
    """A scenario or campaign file is malformed or asks for something impossible."""


class DesignModelError(InputError):
    """The design-model data are malformed or violate an assumption of the design."""


class TrimError(InputError):
    """The airframe could not be trimmed at the requested flight condition.

    The plant raises it with the reason alone; a run re-raises it naming the scenario file and its
    ``initial`` keys (``cosim.runs.runner``), so the CLI prints one line and exits 2 like any bad input.
    """

    def __init__(self, reason, source="", key=""):
        super().__init__(source, key, reason)

    def __reduce__(self):
        return type(self), (self.reason, self.source, self.key)


class UnknownSurfaceError(KeyError, ValueError):
    """A plant was asked about a surface it does not have (both plants raise it).

    A KeyError and a ValueError, so callers that caught either (the linear plant raised KeyError,
    the JSBSim plant ValueError) still catch it; its text is the message itself (not KeyError's
    quoted repr).
    """

    def __str__(self):
        return str(self.args[0]) if self.args else ""


class PlantFailure(RuntimeError):
    """The plant stopped or produced non-finite states during a run (a run outcome, not a bug).

    Raised by the JSBSim plant; lives here, free of jsbsim, so the loop catches it by type.
    """


class ControllerFailure(RuntimeError):
    """The controller failed during a run (an FMU returned an error status, or non-finite commands).

    A run outcome like :class:`PlantFailure`: the loop ends the run as failed with this message and
    keeps the data recorded so far.
    """


def _read_bytes(path, error_type, missing):
    """The bytes of the regular file ``path``; every way the read can fail raises ``error_type``."""
    source = str(path)
    try:
        # O_NONBLOCK: opening a FIFO with no writer must not hang; it is refused below as not a file.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error_type(source, "", missing) from None
    except IsADirectoryError:
        raise error_type(source, "", "is a directory, not a file") from None
    except PermissionError:
        raise error_type(source, "", "cannot be read: permission denied") from None
    except OSError as exc:
        raise error_type(source, "", f"cannot be read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error_type(source, "", "is a directory, not a file")
        if not stat.S_ISREG(mode):
            raise error_type(source, "", "is not a regular file (a FIFO, socket or device)")
        chunks = []
        while chunk := os.read(fd, 1 << 20):
            chunks.append(chunk)
        return b"".join(chunks)
    except OSError as exc:
        raise error_type(source, "", f"cannot be read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def _decode(data, source, error_type):
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error_type(source, "", f"not a UTF-8 text file (byte {exc.start}: "
                                     f"{data[exc.start:exc.start + 1]!r}); is it binary?") from None


def read_toml(path, error_type, missing="no such file"):
    """Parse the TOML file ``path``.

    Raises
    ------
    InputError
        ``error_type(path, "", reason)`` when the file is missing, a directory, not a regular file,
        not readable (permissions, I/O error), not UTF-8 text (binary) or not valid TOML.
    """
    import tomllib

    source = str(path)
    text = _decode(_read_bytes(path, error_type, missing), source, error_type)
    if "\x00" in text:
        raise error_type(source, "", "contains NUL bytes: a binary file, not TOML")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error_type(source, "", f"not valid TOML: {exc}") from None


def read_json(path, error_type, missing="no such file"):
    """Parse the JSON file ``path``; every failure is ``error_type(path, "", reason)`` as in
    :func:`read_toml`."""
    source = str(path)
    text = _decode(_read_bytes(path, error_type, missing), source, error_type)
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:   # JSONDecodeError is a ValueError
        raise error_type(source, "", f"not valid JSON: {str(exc)[:200]}") from None
