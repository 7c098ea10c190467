"""The night's files for CI servers, written beside ``summary.json``: ``junit.xml``
(:mod:`cosim.nightly.junit`) and ``summary.md`` (:mod:`cosim.nightly.summary_markdown`), and the
JUnit file once more where ``--junit FILE`` names it."""

from pathlib import Path

from cosim.nightly.junit import write_junit
from cosim.nightly.summary_markdown import write_summary_markdown

#: The files this module writes into the night folder.
CI_OUTPUTS = ("junit.xml", "summary.md")


def write_ci_outputs(out_dir, summary, junit=None):
    """Write ``junit.xml`` and ``summary.md`` into ``out_dir`` (and the JUnit file to ``junit``
    when given), each atomically. ``summary``: the night's summary as in ``summary.json``."""
    out_dir = Path(out_dir)
    write_junit(out_dir / "junit.xml", summary, out_dir)
    write_summary_markdown(out_dir / "summary.md", summary)
    if junit is not None:
        write_junit(junit, summary, out_dir)
