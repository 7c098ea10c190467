"""The issue 20 map's verdicts (cosim/analysis/robustness_map.py) by the criteria committed in
docs/robustness.md: a run holds its fault when it and its twin flew to the end, no default limit
broke and its deviation is within the fault's limit; the jam's limit is the LQR baseline's on the
same seed when that is larger than 0.5 deg."""

import pandas as pd

from cosim.analysis.robustness_map import configuration_table, holds, jam_limits, why

SEED = "turbulence.seed+noise.seed"


def _rows():
    return pd.DataFrame(
        {
            SEED: [1, 2, 3, 1],
            "status": ["ok", "ok", "ok", "diverged"],
            "reason": ["", "", "", "stall"],
            "twins.nominal.status": ["ok", "ok", "ok", "diverged"],
            "fpa_max_dev_from_nominal_deg": [0.4, 0.9, 0.3, 0.0],
            "threshold.q_osc_amplitude_deg_s.source": ["default"] * 4,
            "threshold.q_osc_amplitude_deg_s.pass": [True, True, False, True],
            "threshold.fpa_max_error_deg.source": ["scenario"] * 4,
            "threshold.fpa_max_error_deg.pass": [False] * 4,  # a scenario threshold: not counted
        }
    )


def test_a_run_holds_by_flight_default_limits_and_deviation():
    rows = _rows()
    assert holds(rows, 0.5).tolist() == [True, False, False, False]
    assert why(rows.iloc[1]) == "deviation 0.90 deg above the limit"
    assert why(rows.iloc[2]) == "default limit: q_osc_amplitude_deg_s"
    assert why(rows.iloc[3]) == "lost: stall"


def test_the_jam_limit_is_the_larger_of_half_a_degree_and_the_baseline_on_the_seed():
    rows = _rows()
    limits = jam_limits(rows, SEED, {1: 0.3, 2: 1.2})
    assert limits.tolist() == [0.5, 1.2, 0.5, 0.5]
    assert holds(rows, limits).tolist() == [True, True, False, False]


def test_a_configuration_holds_only_with_both_faults_on_every_seed():
    a = _rows().iloc[:3].assign(fault="stab_runaway", cfg="x")
    b = _rows().iloc[:3].assign(fault="elev_jam", cfg="x")
    runs = pd.concat([a, b], ignore_index=True)
    runs["holds"] = True
    assert configuration_table(runs, ["cfg"], SEED)["holds"].tolist() == [True]
    runs.loc[4, "holds"] = False
    table = configuration_table(runs, ["cfg"], SEED)
    assert table["holds"].tolist() == [False] and table["elev_jam_held"].tolist() == [2]
