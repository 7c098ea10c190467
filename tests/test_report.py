"""The run report on a synthetic run table built here (a report test needs a table, not a
flight)."""

import base64
import io
import re

import matplotlib.image
import numpy as np
import pandas as pd
import pytest

from cosim.analysis.metrics import compute_metrics
from cosim.config.scenario import load_scenario
from cosim.infra.units import RAD_PER_DEG
from cosim.report.run_report import write_run_report

LIMITS = {
    "elevator": {
        "min_rad": -25 * RAD_PER_DEG,
        "max_rad": 15 * RAD_PER_DEG,
        "rate_limit_rad_s": 40 * RAD_PER_DEG,
        "lag_s": 0.05,
    },
    "stabilizer": {
        "min_rad": -12 * RAD_PER_DEG,
        "max_rad": 3 * RAD_PER_DEG,
        "rate_limit_rad_s": 10 * RAD_PER_DEG,
        "lag_s": 0.1,
    },
}


def synthetic_table(duration_s=20.0, rate_hz=60, chatter=False):
    """Every column a run writes, with plausible shapes: a filtered 3-deg step, a stabilizer
    runaway."""
    t = np.arange(int(duration_s * rate_hz) + 1) / rate_hz
    s = np.clip(t - 2.0, 0.0, None)
    ref = 3 * RAD_PER_DEG * (1 - (1 + s / 2.0) * np.exp(-s / 2.0))
    stab = np.clip(
        -2 * RAD_PER_DEG + 1 * RAD_PER_DEG * np.clip(t - 8.0, 0, None), None, 3 * RAD_PER_DEG
    )
    if chatter:
        stab = stab + 0.1 * RAD_PER_DEG * np.sin(2 * np.pi * 20.0 * t)
    cols = {"time_s": t, "ref.fpa_rad": ref, "fault.active": t >= 8.0}
    for prefix, bias in (("plant", 0.0), ("nominal", 0.05), ("linear_cl", -0.05)):
        cols[f"{prefix}.fpa_rad"] = ref + bias * RAD_PER_DEG * np.sin(t)
        cols[f"{prefix}.q_rad_s"] = np.gradient(ref, t)
        cols[f"{prefix}.vtas_mps"] = 92.6 + 0.2 * np.sin(0.5 * t)
        cols[f"{prefix}.alpha_rad"] = 2 * RAD_PER_DEG + 0.1 * ref
        cols[f"{prefix}.theta_rad"] = cols[f"{prefix}.alpha_rad"] + cols[f"{prefix}.fpa_rad"]
        cols[f"{prefix}.altitude_m"] = 600.0 + 4.8 * s
        cols[f"{prefix}.elevator_rad"] = -0.5 * ref - (stab + 2 * RAD_PER_DEG) * 2.2
        cols[f"{prefix}.stabilizer_rad"] = stab if prefix == "plant" else -2 * RAD_PER_DEG - ref
        cols[f"{prefix}.epr"] = 1.2 + 0.01 * ref
        cols[f"{prefix}.sigma"] = 0.01 * np.exp(-t)
    cols["linear.fpa_rad"] = ref + 0.02 * RAD_PER_DEG
    cols["linear.alpha_rad"] = cols["plant.alpha_rad"]
    for name in ("elevator_rad", "stabilizer_rad", "epr"):
        cols[f"cmd.{name}"] = cols[f"plant.{name}"] + 0.001
        cols[f"ctrl.{name}"] = cols[f"plant.{name}"]
    cols["ctrl.sigma"] = cols.pop("plant.sigma")
    cols["obs.error_norm"] = 0.01 * np.exp(-2 * t) + 1e-6
    cols["obs.err.q_rad_s"] = 0.001 * np.exp(-2 * t)
    cols["obs.err.theta_rad"] = 0.0087 * np.exp(-2 * t)
    return pd.DataFrame(cols)


def manifest_for(scenario):
    return {
        "scenario": scenario.as_dict(),
        "scenario_hash": scenario.hash,
        "git_revision": "abc123+dirty",
        "packages": {"jsbsim": "1.3.3", "numpy": np.__version__},
        "seeds": {"noise": None, "turbulence": None},
        "design": {"source": "build_design('paper')", "hash": "d" * 64, "gains": "paper"},
        "controller": {"mode": "fixed", "rho": 2.0, "delta": 0.05, "rate_hz": 60},
        "trim": {"mass_kg": 263000.0, "alpha_rad": 0.03, "stabilizer_rad": -0.035},
        "surface_limits": LIMITS,
        "timing": {"plant_rate_hz": 120, "controller_rate_hz": 60},
    }


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "rep.toml"
    path.write_text(
        '[scenario]\nname = "rep"\nverifies = "the report shows <everything>"\nduration_s = 20.0\n'
        "[timing]\ncontroller_rate_hz = 60\n"
        '[[faults]]\nsurface = "stabilizer"\nkind = "runaway"\nstart_s = 8.0\nrate_deg_s = '
        '1.0\nstop = "max"\n'
        "[thresholds]\nfpa_max_dev_from_nominal_deg = 0.5\nmax_abs_sigma = 0.001\n"
    )
    return load_scenario(path)


def pngs(page):
    found = re.findall(r"src=[\'\"]data:image/png;base64,([A-Za-z0-9+/=]+)[\'\"]", page)
    images = []
    for data in found:
        raw = base64.b64decode(data, validate=True)
        assert raw[:8] == b"\x89PNG\r\n\x1a\n"
        images.append(matplotlib.image.imread(io.BytesIO(raw), format="png"))
    return images


@pytest.mark.slow  # issue 22: not in make test-fast
def test_report_is_one_self_contained_page_with_figures_thresholds_and_provenance(
    tmp_path, scenario
):
    table = synthetic_table()
    metrics = compute_metrics(
        table, scenario, {"status": "ok", "reason": "", "time_s": 20.0}, LIMITS
    )
    out = tmp_path / "run" / "report.html"
    write_run_report(out, table, metrics, manifest_for(scenario))
    assert [p.name for p in out.parent.iterdir()] == [
        "report.html"
    ]  # no temporary file left behind
    page = out.read_text()
    images = pngs(page)
    # states, surfaces, observer, linear, oscillation, chatter, and the FPA against the lock-step
    # prediction (validity); the last was missed while its <img> quoted its src differently from the
    # others
    assert len(images) == 7
    assert all(img.shape[0] > 200 and img.shape[1] > 400 for img in images)
    assert "could not be drawn" not in page
    assert (
        "http://" not in page and "https://" not in page and "<script" not in page
    )  # nothing fetched
    # Thresholds table: both rows, with their verdicts (sigma's 0.01 breaks its 0.001 limit).
    row = re.search(
        r"<tr><td>max_abs_sigma</td><td class='num'>([^<]+)</td><td class='num'>0.001</td>"
        r"<td>scenario</td><td class='fail'>FAIL</td></tr>",
        page,
    )
    assert row and float(row.group(1)) == pytest.approx(0.01, rel=1e-3)
    assert re.search(
        r"<tr><td>fpa_max_dev_from_nominal_deg</td>.*?<td>scenario</td><td "
        r"class='pass'>pass</td></tr>",
        page,
    )
    assert "FAILED" in page  # the verdict box says so
    assert "No chatter." in page and "Sustained oscillation beyond its limit" not in page
    assert scenario.hash in page and "abc123+dirty" in page and "1.3.3" in page
    assert "&lt;everything&gt;" in page  # user text is escaped


@pytest.mark.slow  # issue 22: not in make test-fast
def test_report_states_chatter_plainly(tmp_path, scenario):
    table = synthetic_table(chatter=True)
    metrics = compute_metrics(table, scenario, {"status": "ok"}, LIMITS)
    assert metrics["chatter"]["stabilizer"]["detected"]
    out = tmp_path / "report.html"
    write_run_report(out, table, metrics, manifest_for(scenario))
    page = out.read_text()
    assert "Chatter detected." in page
    assert re.search(r"stabilizer: <span class='fail'>CHATTER</span>", page)
    # The synthetic elevator follows the stabilizer (-2.2 x), so it chatters too: the page says what
    # the metric says.
    assert metrics["chatter"]["elevator"]["detected"]
    assert re.search(r"elevator: <span class='fail'>CHATTER</span>", page)
    assert len(pngs(page)) == 7  # the seven figures of the test above


@pytest.mark.slow  # issue 22: not in make test-fast
def test_report_of_a_short_diverged_run_with_missing_columns(tmp_path, scenario):
    table = (
        synthetic_table()
        .iloc[:40]
        .drop(columns=["nominal.fpa_rad", "linear.fpa_rad", "obs.err.q_rad_s"])
    )
    status = {"status": "diverged", "reason": "alpha above 20 deg at t = 0.650 s", "time_s": 0.65}
    metrics = compute_metrics(table, scenario, status, LIMITS)
    out = tmp_path / "report.html"
    write_run_report(out, table, metrics, manifest_for(scenario))
    page = out.read_text()
    assert "could not be drawn" not in page and len(pngs(page)) == 6
    assert "diverged" in page and "alpha above 20 deg" in page


@pytest.mark.slow  # issue 22: not in make test-fast
def test_report_names_a_slow_limit_cycle_apart_from_chatter(tmp_path, scenario):
    table = synthetic_table()
    # The airframe's delta = 0.1 symptom: surfaces oscillating at ~1.1 Hz for the whole flight.
    table["plant.elevator_rad"] += 3 * RAD_PER_DEG * np.sin(2 * np.pi * 1.1 * table["time_s"])
    metrics = compute_metrics(table, scenario, {"status": "ok"}, LIMITS)
    out = tmp_path / "report.html"
    write_run_report(out, table, metrics, manifest_for(scenario))
    page = out.read_text()
    assert re.search(r"elevator: <span class='pass'>no chatter</span>", page)
    # The windowed verdict names the oscillation, and the run fails for it: never "no oscillation".
    assert "Sustained oscillation beyond its limit: the run fails for it." in page
    assert "No sustained oscillation at the end of the run" not in page
    # 1.1 Hz read at 60 Hz: a period of 54.5 samples, read to the sample (1.11 Hz).
    assert re.search(r"elevator: <span class='fail'>oscillates \+-3 deg at 1.1\d* Hz", page)
    assert not metrics["passed"] and "FAILED" in page
    assert re.search(
        r"<li>elevator oscillates \+-3 deg at 1.1\d* Hz.*?amplitude limit \(default\)</li>", page
    )
    assert re.search(
        r"<tr><td>elevator_osc_amplitude_deg</td><td class='num'>3</td>"
        r"<td class='num'>1</td><td>default</td><td class='fail'>FAIL</td></tr>",
        page,
    )
