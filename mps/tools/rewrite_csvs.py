"""Rewrite the plain CSV copies (and their .csv.json sidecars) of every netCDF table.

    python -m mps.tools.rewrite_csvs [TABLES_DIR]     (default results/tables)

The .nc files are only read.
"""
import argparse

from mps.study.archive import rewrite_csvs
from mps.tools import existing_dir


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tables", nargs="?", default="results/tables",
                    help="the tables directory (default %(default)s)")
    a = ap.parse_args(argv)
    for p in rewrite_csvs(existing_dir(ap, a.tables, "tables directory", "*.nc")):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
