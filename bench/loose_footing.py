"""The loose points of footing runs (docs/loose.md): per step of each run folder's gauss.h5, the lowest
mean stress of any Gauss point, where, its contacts, how many points are loose and how many have no
contact; the bearing pressure from the record file; and whether two runs' record files are the same
text in every column but the wall time.

    .venv/bin/python -m bench.loose_footing --run runs/footing-10pc --compare runs/footing-base runs/footing-new

Writes docs/loose/footing_<run folder name>.csv and docs/loose/footing_compare.json.
"""
import argparse
import csv
import json
import os

import h5py
import numpy as np

from multiscale.tensors import mean_and_deviatoric

OUT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "loose")
RECORD = "footing.csv"
COLUMNS = ("step", "settlement_ratio", "bearing_pressure", "cutbacks", "newton_iterations", "loose_points",
           "points_without_contact", "lowest_p", "lowest_p_point", "lowest_p_contacts", "lowest_p_x", "lowest_p_y")


def read_records(folder):
    with open(os.path.join(folder, RECORD), newline="") as f:
        return list(csv.reader(f))


def steps_of(folder):
    """One row per saved step of the run's gauss.h5 (COLUMNS)."""
    records = {int(r["step"]): r for r in csv.DictReader(open(os.path.join(folder, RECORD), newline=""))}
    rows = []
    with h5py.File(os.path.join(folder, "gauss.h5"), "r") as h5:
        for name in sorted(h5):
            g, step = h5[name], int(h5[name].attrs["step"])
            p = -mean_and_deviatoric(g["stress"][:])[0] + 0.0
            i = int(np.argmin(p))
            rec = records[step]
            rows.append(dict(step=step, settlement_ratio=rec["settlement_ratio"],
                             bearing_pressure=rec["bearing_pressure"], cutbacks=rec["cutbacks"],
                             newton_iterations=rec["newton_iterations"],
                             loose_points=int(g["loose"][:].sum()) if "loose" in g else "",
                             points_without_contact=int((g["contacts"][:] == 0).sum()), lowest_p=repr(float(p[i])),
                             lowest_p_point=i, lowest_p_contacts=int(g["contacts"][i]),
                             lowest_p_x=repr(float(g["coordinates"][i, 0])),
                             lowest_p_y=repr(float(g["coordinates"][i, 1]))))
    return rows


def compare(a, b):
    """Whether two record files are the same text in every column but the wall time."""
    ra, rb = read_records(a), read_records(b)
    keep = [i for i, h in enumerate(ra[0]) if not h.startswith("wall_time")]
    differ = [[n, ra[0][i]] for n, (x, y) in enumerate(zip(ra[1:], rb[1:]), 1) for i in keep if x[i] != y[i]]
    return {"runs": [os.path.relpath(a), os.path.relpath(b)], "header_same": ra[0] == rb[0],
            "rows": [len(ra) - 1, len(rb) - 1],
            "columns_compared": [ra[0][i] for i in keep], "differing_cells": differ,
            "identical": ra[0] == rb[0] and len(ra) == len(rb) and not differ}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="append", default=[], help="a footing run folder (repeatable)")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"), help="two run folders whose records to compare")
    args = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    for folder in args.run:
        path = os.path.join(OUT, f"footing_{os.path.basename(os.path.normpath(folder)).replace('footing-', '')}.csv")
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS)
            w.writeheader()
            w.writerows(steps_of(folder))
        print("wrote", os.path.relpath(path))
    if args.compare:
        result = compare(*args.compare)
        with open(os.path.join(OUT, "footing_compare.json"), "w") as f:
            json.dump(result, f, indent=1)
        print(json.dumps({k: v for k, v in result.items() if k != "columns_compared"}))


if __name__ == "__main__":
    main()
