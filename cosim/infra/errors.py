"""Typed errors for bad input. The CLI prints them as one line and exits with status 2."""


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
    ``initial`` keys (``cosim.runs.runner``), so the CLI prints one line and exits 2 like any bad
    input.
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


class CommandFailure(RuntimeError):
    """A command that could not do what it was asked, for a reason that is not bad input (e.g. a
    worker flying an explain rung died): one line on stderr, exit status 1, nothing written."""
