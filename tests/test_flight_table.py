"""The flight table written with pyarrow alone: the same parquet bytes pandas wrote, and the same
DataFrame read back; a run's process does not import pandas."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.sim.flight_table import FlightTable

ROOT = Path(__file__).resolve().parents[1]


def _table():
    rng = np.random.default_rng(7)
    values = rng.normal(size=(257, 4))
    values[3, 1] = np.nan  # a NaN stays a value, not a null
    flags = rng.random(257) > 0.5
    table = FlightTable(["time_s", "a", "b", "c"], values, [(2, "fault.active", flags)])
    table["nominal.a"] = np.full(257, np.nan)
    return table


def _frame_as_loop_built_it(table):
    """The DataFrame the loop built before issue 22, column by column."""
    return pd.DataFrame({name: table[name] for name in table.columns})


def test_columns_in_order_with_insertions_and_appended():
    table = _table()
    assert table.columns == ("time_s", "a", "fault.active", "b", "c", "nominal.a")
    assert len(table) == 257 and "b" in table and "z" not in table
    assert table["fault.active"].dtype == bool


def test_parquet_bytes_are_pandas_bytes(tmp_path):
    table = _table()
    ours, theirs = tmp_path / "ours.parquet", tmp_path / "pandas.parquet"
    table.write_parquet(ours)
    _frame_as_loop_built_it(table).to_parquet(theirs, index=False)
    assert ours.read_bytes() == theirs.read_bytes()


def test_read_back_and_to_pandas_equal_the_frame(tmp_path):
    table = _table()
    table.write_parquet(tmp_path / "t.parquet")
    expected = _frame_as_loop_built_it(table)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "t.parquet"), expected)
    pd.testing.assert_frame_equal(table.to_pandas(), expected)


def test_bad_column_is_refused():
    table = _table()
    with pytest.raises(ValueError, match="shape"):
        table["short"] = np.zeros(3)
    table["ints"] = np.arange(257)
    with pytest.raises(TypeError, match="ints"):
        table.to_arrow()


def test_run_process_imports_neither_pandas_nor_scipy_linalg(tmp_path):
    """The shipped 60 s run with the paper's gains writes its folder without pandas or
    scipy.linalg (the design and the discretized matrices from the caches, filled by a first
    run); nor matplotlib without its report."""
    scenario = ROOT / "scenarios" / "stab_runaway.toml"
    code = (
        "import sys, runpy\n"
        "sys.argv = ['cosim', 'run', sys.argv[1], '--no-report', '--out', sys.argv[2]]\n"
        "try:\n"
        "    runpy.run_module('cosim', run_name='__main__')\n"
        "except SystemExit as exc:\n"
        "    assert not exc.code, exc.code\n"
        "print(sorted(m for m in ('pandas', 'scipy.linalg', 'matplotlib') if m in sys.modules))\n"
    )
    for attempt in ("first", "second"):
        proc = subprocess.run(
            [sys.executable, "-c", code, str(scenario), str(tmp_path / attempt)],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "[]", proc.stdout[-500:]
    assert (tmp_path / "second" / "timeseries.parquet").is_file()
