"""Fly every shipped scenario and print one SHA-256 per time-series column.

A refactoring that claims "every shipped scenario flies bit for bit as before" runs this before and
after the change and compares the two outputs (``diff`` or ``--compare FILE``)::

    python tools/timeseries_digest.py --json before.json          # on the old revision
    python tools/timeseries_digest.py --compare before.json   # on the new one: exit 1 on a change

Each scenario flies with ``cosim run --no-report`` into a temporary folder; a column's digest is
the SHA-256 of its values' bytes (float64, little-endian; other types through their Arrow
representation), so a single bit of difference in any sample of any column shows.
"""

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]


def shipped_scenarios():
    """Every scenario file under scenarios/ (README and profiles aside), sorted."""
    return sorted(p for p in (ROOT / "scenarios").rglob("*.toml"))


def column_digests(parquet_path):
    """``{column: sha256 hex}`` of one time series."""
    table = pq.read_table(parquet_path)
    out = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        digest = hashlib.sha256()
        for buf in col.buffers():
            if buf is not None:
                digest.update(memoryview(buf))
        digest.update(str(col.type).encode())
        out[name] = digest.hexdigest()
    return out


def fly(scenario, workdir):
    out = Path(workdir) / scenario.relative_to(ROOT / "scenarios").with_suffix(
        ""
    ).as_posix().replace("/", "__")
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(scenario), "--no-report", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    ts = out / "timeseries.parquet"
    if not ts.is_file():
        return {"error": f"exit {proc.returncode}: {proc.stderr.strip()[-300:]}"}
    return column_digests(ts)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the digests to this file")
    parser.add_argument(
        "--compare", help="compare with digests written earlier; exit 1 on a change"
    )
    parser.add_argument("--jobs", type=int, default=2, help="scenarios flown at once (default 2)")
    args = parser.parse_args(argv)
    scenarios = shipped_scenarios()
    with tempfile.TemporaryDirectory() as work:
        with ThreadPoolExecutor(args.jobs) as pool:
            results = dict(
                zip(
                    (s.relative_to(ROOT).as_posix() for s in scenarios),
                    pool.map(lambda s: fly(s, work), scenarios),
                )
            )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, sort_keys=True))
    if not args.compare:
        for name, cols in results.items():
            print(
                f"{name}: {len(cols)} columns"
                if "error" not in cols
                else f"{name}: {cols['error']}"
            )
        return 0
    before = json.loads(Path(args.compare).read_text())
    changed = 0
    for name in sorted(set(before) | set(results)):
        a, b = before.get(name), results.get(name)
        if a == b:
            print(f"{name}: identical ({len(b)} columns)")
            continue
        changed += 1
        if a is None or b is None:
            print(f"{name}: only {'after' if a is None else 'before'}")
            continue
        diff = sorted(c for c in set(a) | set(b) if a.get(c) != b.get(c))
        print(
            f"{name}: CHANGED {len(diff)} of {len(set(a) | set(b))} columns: {', '.join(diff[:8])}"
        )
    print(f"{len(results) - changed} of {len(set(before) | set(results))} scenarios bit-identical")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
