"""``python -m cosim bench --quick``: every measurement runs and gives a finite positive figure.

No timed assertion (the machine is shared): only that the figures exist, are finite and positive,
and are written with the machine's description. Budget: under 60 s (the quick mode flies 20 s
scenarios with their first FPA step only, a 4-run campaign of 12 s flights twice, and a 20 s run
in a child process).
"""

import json
import math

import pytest

from cosim.benchmark import bench
from cosim.cli import main as cli_main

# Not in `make test-fast` (issue 22): cosim bench --quick, every measurement and a campaign.
pytestmark = pytest.mark.slow


FIGURES = (
    "bare_steps_per_s",
    "cosim_steps_per_s",
    "ratio",
    "ratio_by_controller",
    "run_wall_s",
    "run_process_s",
    "report_over_run",
    "explain_over_run",
    "design_s",
    "design_without_cross_checks_s",
    "campaign_efficiency_2w",
    "campaign_efficiency_2w_end_to_end",
    "peak_rss_mb",
)


@pytest.fixture(scope="module")
def quick_record(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "bench.json"
    status = cli_main(["bench", "--quick", "--json", str(path)])
    return status, path


def test_quick_bench_writes_every_figure(quick_record):
    status, path = quick_record
    assert status == 0
    record = json.loads(path.read_text(encoding="utf-8"))
    assert tuple(record["figures"]) == FIGURES
    for name, value in record["figures"].items():
        for v in value.values() if isinstance(value, dict) else [value]:
            assert math.isfinite(v) and v > 0.0, name
    assert set(record["figures"]["ratio_by_controller"]) == {"ism_uio", "statespace", "fmu"}
    assert set(record["figures"]["explain_over_run"]) == {"in_process", "workers_2"}
    assert record["details"]["explain_over_run"]["flights"] == 17
    assert record["quick"] is True
    assert {"platform", "cpu_count", "python"} <= set(record["machine"])
    assert record["git_revision"] and record["packages"]["jsbsim"]
    assert set(record["goals"]) == {
        "ratio",
        "run_process_s",
        "report_over_run",
        "explain_over_run.in_process",
        "design_s",
        "design_without_cross_checks_s",
        "campaign_efficiency_2w",
        "campaign_efficiency_2w_end_to_end",
        "ratio_by_controller.ism_uio",
        "ratio_by_controller.statespace",
    }
    for goal in record["goals"].values():
        assert isinstance(goal["met"], bool)


def test_quick_bench_flew_what_it_claims(quick_record):
    _, path = quick_record
    record = json.loads(path.read_text(encoding="utf-8"))
    figures, details = record["figures"], record["details"]
    # The ratio is the two stepping rates of this same call.
    assert figures["ratio"] == pytest.approx(
        figures["cosim_steps_per_s"] / figures["bare_steps_per_s"], rel=1e-12
    )
    # The rate is over the frames flown: up to the recorded stop (the whole 51 s when the flight is
    # ok; a flight the monitor stops is measured too, and says so).
    loop = details["stepping"]["cosim"][0]
    assert loop["status"] in ("ok", "diverged")
    assert loop["steps"] == round(loop["stop_time_s"] * bench.RATE_HZ) > 0
    if loop["status"] == "ok":
        assert loop["steps"] == round(bench.QUICK_DURATION_S * bench.RATE_HZ)
    assert details["run_wall_s"]["status"] in ("ok", "diverged")
    # Each kind flew stab_runaway (the FMU is the paper's law exported: it flies like the native
    # one).
    kinds = details["ratio_by_controller"]
    for kind, flight in kinds["flights"].items():
        assert flight["status"] in ("ok", "diverged"), kind
        assert figures["ratio_by_controller"][kind] == pytest.approx(
            flight["cosim_steps_per_s"] / flight["bare_steps_per_s"], rel=1e-12
        )
        assert kinds["step_us"][kind] > 0.0
    assert kinds["flights"]["fmu"]["stop_time_s"] == kinds["flights"]["ism_uio"]["stop_time_s"]
    assert details["peak_rss_mb"]["status"] in ("ok", "diverged")
    one, two = (
        details["campaign_efficiency_2w"]["one_worker"],
        details["campaign_efficiency_2w"]["two_workers"],
    )
    assert one["runs"] == two["runs"] == 4 and one["failed"] == two["failed"] == 0
    assert one["workers"] == 1 and two["workers"] == 2
    # Both efficiencies are ratios of this call's own passes: steady state (the figure) and end to
    # end.
    campaign = details["campaign_efficiency_2w"]
    assert figures["campaign_efficiency_2w"] == pytest.approx(
        two["steady_runs_per_s"] / (2 * one["steady_runs_per_s"]), rel=1e-12
    )
    assert campaign["end_to_end_efficiency"] == pytest.approx(
        two["runs_per_s"] / (2 * one["runs_per_s"]), rel=1e-12
    )
    assert figures["campaign_efficiency_2w_end_to_end"] == campaign["end_to_end_efficiency"]
    # The whole-process pair: the report ratio is of this call's own alternated processes.
    process = details["run_process_s"]
    assert process["repeats"] == 1  # quick: one pair after the warm-up
    assert figures["run_process_s"] == process["run_process_walls_s"][0]
    assert figures["report_over_run"] == pytest.approx(
        process["with_report_walls_s"][0] / process["run_process_walls_s"][0], rel=1e-12
    )
    for p in campaign["passes"]:
        assert (
            0 < p["first_results_s"] < p["wall_s"] and p["steady_runs"] == p["runs"] - p["workers"]
        )
