"""Rewrite the plain CSV copies (and their .csv.json sidecars) of every netCDF table.

    python -m mps.tools.rewrite_csvs [TABLES_DIR]     (default results/tables)

The .nc files are only read.
"""
import sys

from mps.study.archive import rewrite_csvs

if __name__ == "__main__":
    for p in rewrite_csvs(sys.argv[1] if len(sys.argv) > 1 else "results/tables"):
        print(p)
