"""Wall and CPU time by rule from Snakemake `benchmark:` files, after a run.

    python -m mps.tools.cpu_by_rule [RESULTS_DIR] [--out FILE.csv]

Reads RESULTS_DIR/benchmarks/<rule>[/<run file>].tsv (default RESULTS_DIR:
results) and prints jobs, summed wall seconds (column s) and summed CPU seconds
(cpu_time) per rule, and the total.
"""
import argparse
import sys
from pathlib import Path

import pandas as pd

from mps.tools import existing_dir


def cpu_by_rule(results_dir):
    bench = Path(results_dir) / "benchmarks"
    rows = []
    for f in sorted(bench.rglob("*.tsv")):
        rel = f.relative_to(bench)
        rule = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        try:
            df = pd.read_csv(f, sep="\t")
        except pd.errors.EmptyDataError:       # an empty file: a job killed before it wrote
            df = pd.DataFrame()
        if df.empty or not {"s", "cpu_time", "max_rss"} <= set(df.columns):
            # a benchmark file cut short (a killed job) or not Snakemake's: say so, go on
            print(f"cpu_by_rule: {f}: not a Snakemake benchmark file (no row of s, cpu_time, "
                  "max_rss), left out", file=sys.stderr)
            continue
        rows.append({"rule": rule, "wall_s": float(df["s"].iloc[-1]),
                     "cpu_s": float(pd.to_numeric(df["cpu_time"], errors="coerce").iloc[-1]),
                     "max_rss_mb": float(pd.to_numeric(df["max_rss"], errors="coerce").iloc[-1])})
    if not rows:
        return pd.DataFrame(columns=["jobs", "wall_s", "cpu_s", "max_rss_mb"])
    df = pd.DataFrame(rows)
    out = df.groupby("rule").agg(jobs=("wall_s", "size"), wall_s=("wall_s", "sum"), cpu_s=("cpu_s", "sum"),
                                 max_rss_mb=("max_rss_mb", "max"))
    out.loc["total"] = [out["jobs"].sum(), out["wall_s"].sum(), out["cpu_s"].sum(), out["max_rss_mb"].max()]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results_dir", nargs="?", default="results",
                    help="a results directory with benchmarks/ (default %(default)s)")
    ap.add_argument("--out", default=None, help="also write the table to this CSV file")
    a = ap.parse_args(argv)
    existing_dir(ap, Path(a.results_dir) / "benchmarks", "benchmarks directory", "**/*.tsv")
    if a.out is not None:
        from mps.errors import ParameterError
        from mps.provenance import check_writable
        try:
            check_writable(a.out)
        except ParameterError as e:
            ap.error(str(e))
    table = cpu_by_rule(a.results_dir)
    print(table.round(1).to_string())
    if a.out:
        table.to_csv(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
