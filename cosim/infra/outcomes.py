"""How a flight or a run ended: a status (:class:`RunStatus`) and its reason (:class:`Outcome`).

Every layer speaks these: the loop sets them, the runner records them, campaign rows, nightly
verdicts and the reports read them. ``RunStatus`` is a ``str`` enum, so its members compare equal to
the words written in ``metrics.json``, ``manifest.json``, campaign results and the nightly history
(``RunStatus.OK == "ok"``), and JSON writes them as those words.
"""

from dataclasses import dataclass
from enum import StrEnum


class RunStatus(StrEnum):
    """How a flight, or the run that flew it, ended."""

    #: Flew to the end of the scenario.
    OK = "ok"
    #: The envelope monitor stopped it (the aircraft left the envelope, a value went non-finite).
    DIVERGED = "diverged"
    #: The plant raised a plant failure, or a campaign run could not be flown at all.
    FAILED = "failed"
    #: A nightly worker crashed before the run returned a status of its own.
    ERROR = "error"


@dataclass(frozen=True)
class Outcome:
    """How one flight ended.

    Attributes
    ----------
    status : RunStatus
    reason : str
        Why it stopped early, in words (with the time); empty when ``status`` is ok.
    time_s : float
        Time of the flight's last recorded row, seconds from the start.
    """

    status: RunStatus
    reason: str
    time_s: float

    @property
    def ok(self):
        """True when the flight flew to its end."""
        return self.status is RunStatus.OK

    def as_dict(self):
        """``{"status", "reason", "time_s"}`` with plain values, as in metrics.json and
        manifest.json."""
        return {"status": self.status.value, "reason": self.reason, "time_s": self.time_s}
