"""Points with the same history share one DEM run (material.similarity): both paper cases at a few
tolerances against the committed make paper runs and their chaotic spread (python -m
bench.adaptivity [--run CASE:TOL ...] [--compare-only]).

Runs (each resumable): runs/adaptivity-<case>-<tol>, the case file (cases/biaxial_<case>.toml) with
material.similarity = tol; their small files go to docs/adaptivity/<case>-<tol>/. Compared with
docs/paper/<case> (the make paper run: tolerance 0) as bench.paper_reference compares its pairs:
relative L2 over the curve, peak, stress at 10 %, bands; beside the chaotic spread (the twin against
the make paper run, docs/paper/reference.csv). Writes docs/adaptivity/runs.csv (a row a run),
docs/adaptivity/active_share.csv (the share of active points per step) and the chart
docs/adaptivity/chart.png.
"""
import argparse
import csv
import json
import os
import subprocess
import sys

import numpy as np

from bench.common import ROOT, band_input, gauss_points, write_rows
from multiscale import analysis, report

TOLERANCES = ("1e-3", "3e-3", "1e-2")
OUT = os.path.join("docs", "adaptivity")
COLUMNS = ["case", "tolerance", "files", "steps", "wall_s", "dem_steps_total", "dem_passes_per_step",
           "dem_work_ratio", "active_share_mean", "active_share_last", "transfers", "newton_iterations_mean",
           "carried_steps", "l2", "peak", "stress_at_10pc", "spread_l2", "l2_over_spread", "bands",
           "inclinations_deg"]


def run_dir(case, tol):
    return os.path.join("runs", f"adaptivity-{case}-{tol}")


def run_or_resume(case, tol):
    out = run_dir(case, tol)
    cmd = [sys.executable, "-m", "multiscale", "run", f"cases/biaxial_{case}.toml", "--workers", "2"]
    cmd += ["--resume", out] if os.path.isfile(os.path.join(ROOT, out, "case.toml")) else ["--out", out]
    subprocess.run(cmd + ["--set", f"material.similarity={tol}"], cwd=ROOT, check=True)
    report.keep_run_files(os.path.join(ROOT, out), os.path.join(ROOT, OUT, f"{case}-{tol}"))


def active_share(folder):
    """The share of active points in each step, from a run's gauss.h5."""
    import h5py
    with h5py.File(os.path.join(folder, "gauss.h5")) as f:
        return np.array([f[s]["active"][()].mean() if "active" in f[s] else 1.0 for s in sorted(f)])


def bands_of(folder, cache):
    """Band inclinations (degrees from horizontal) from a run's gauss.h5, cached in bands.json."""
    if os.path.isfile(os.path.join(folder, "gauss.h5")):
        found = [round(analysis.inclination_from_horizontal(b["angle_deg"]), 1)
                 for b in analysis.shear_bands(*band_input(folder))]
        with open(cache, "w") as f:
            json.dump({"inclinations_deg": found}, f, indent=1)
    with open(cache) as f:
        return json.load(f)["inclinations_deg"]


def similarity_cost(sizes=(512, 8192, 100000), strain_size=3, repeats=3):
    """Time and peak memory of one regrouping (features and grid) at n points, on synthetic
    states spread as a paper case's end: strains up to 10 %, stresses 0-4 p0."""
    import time
    import tracemalloc
    from multiscale import similarity
    rows = []
    for n in sizes:
        rng = np.random.default_rng(n)
        strain = rng.uniform(-0.1, 0.1, (n, strain_size))
        stress = rng.uniform(-4e5, 0.0, (n, strain_size))
        p0, origin, eligible = np.full(n, 1e5), np.zeros(n, dtype=np.int64), np.ones(n, dtype=bool)
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            rep = similarity.groups(similarity.features(strain, stress, p0), origin, 5e-4, eligible)
            best = min(best, time.perf_counter() - t0)
        tracemalloc.start()
        similarity.groups(similarity.features(strain, stress, p0), origin, 5e-4, eligible)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        rows.append({"points": n, "strain_size": strain_size, "seconds": f"{best:.3g}",
                     "peak_mb": round(peak / 2**20, 2), "groups": int(np.unique(rep).size),
                     "n2_matrix_mb": round(n * n * 8 / 2**20, 1)})
    return rows


def spread(case):
    """The chaotic spread's L2: the twin (k + 1 %) against the make paper run (docs/paper/reference.csv)."""
    with open(os.path.join(ROOT, "docs", "paper", "reference.csv"), newline="") as f:
        for r in csv.DictReader(f):
            if r["case"] == case and r["run"] == f"runs/biaxial-{case}" and r["against"].endswith("k5e4-twin"):
                return float(r["l2"])
    raise KeyError(f"no spread row for {case} in docs/paper/reference.csv")


def compare(case, tol):
    """One row of runs.csv: a run against the make paper run (tolerance 0), or None if not finished."""
    files = os.path.join(OUT, f"{case}-{tol}")
    here = os.path.join(ROOT, run_dir(case, tol))
    folder = here if report.finished_runs(((tol, here),)) else os.path.join(ROOT, files)
    base = os.path.join(ROOT, "docs", "paper", case)
    if not report.finished_runs(((tol, folder),)):
        return None
    n = gauss_points(folder)
    rec, ref_rec = report.run_record(folder, n), report.run_record(base, n)
    curve, ref = analysis.load_curve(folder), analysis.load_curve(base)
    err = analysis.curve_errors(ref, curve)
    s10 = float(np.interp(0.1, *curve)) / float(np.interp(0.1, *ref)) - 1
    share = active_share(folder) if os.path.isfile(os.path.join(folder, "gauss.h5")) else None
    if share is not None:
        write_rows(os.path.join(OUT, f"{case}-{tol}", "active_share.csv"),
                   [{"step": i + 1, "active_share": round(float(s), 4)} for i, s in enumerate(share)])
    with open(os.path.join(ROOT, files, "active_share.csv")) as f:
        share = np.array([float(r["active_share"]) for r in csv.DictReader(f)])
    with open(os.path.join(folder, "run_summary.json")) as f:
        transfers = sum(s.get("timing", {}).get("transfers", 0) for s in json.load(f)["segments"])
    bands = bands_of(folder, os.path.join(ROOT, files, "bands.json"))
    ref_bands = json.load(open(os.path.join(base, "bands.json")))["inclinations_deg"]
    sp = spread(case)
    return {"case": case, "tolerance": tol, "files": files, "steps": len(curve[0]), "wall_s": round(rec["wall_time_s"]),
            "dem_steps_total": int(rec["dem_steps_total"]), "dem_passes_per_step": round(rec["dem_passes_per_step"], 3),
            "dem_work_ratio": round(rec["dem_steps_total"] / ref_rec["dem_steps_total"], 4),
            "active_share_mean": round(float(share.mean()), 4), "active_share_last": round(float(share[-1]), 4),
            "transfers": transfers, "newton_iterations_mean": round(rec["newton_iterations_mean"], 2),
            "carried_steps": rec["carried_steps"], "l2": round(err["l2"], 4), "peak": round(err["peak"], 4),
            "stress_at_10pc": round(s10, 4), "spread_l2": sp, "l2_over_spread": round(err["l2"] / sp, 2),
            "bands": f"{len(bands)} vs {len(ref_bands)}",
            "inclinations_deg": " vs ".join(" ".join(f"{x:.0f}" for x in v) for v in (bands, ref_bands))}


def chart(rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for case, mark in (("smooth", "o"), ("rough", "s")):
        rs = [r for r in rows if r["case"] == case]
        sp = spread(case)
        ax.plot([1.0] + [r["dem_work_ratio"] for r in rs], [0.0] + [r["l2"] / sp for r in rs], mark, label=case)
        for r in rs:
            ax.annotate(r["tolerance"], (r["dem_work_ratio"], r["l2"] / sp), fontsize=8)
    ax.axhline(1.5, color="grey", ls="--", lw=0.8)
    ax.text(0.02, 1.55, "1.5 x the chaotic spread", fontsize=8, transform=ax.get_yaxis_transform())
    ax.set_xscale("log")
    ax.set_xlabel("DEM steps / the make paper run's (tolerance 0 at 1)")
    ax.set_ylabel("L2 from the make paper run / chaotic spread")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(ROOT, OUT, "chart.png"), dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", metavar="CASE:TOL", help="runs to make, e.g. rough:1e-3 "
                    f"(default: both cases at {', '.join(TOLERANCES)})")
    ap.add_argument("--compare-only", action="store_true", help="run nothing: compare the runs there are")
    ap.add_argument("--cost", action="store_true", help="run nothing: time the grid at 512, 8192, 100000 points")
    a = ap.parse_args(argv)
    os.makedirs(os.path.join(ROOT, OUT), exist_ok=True)
    if a.cost:
        write_rows(os.path.join(OUT, "similarity_cost.csv"), similarity_cost() + similarity_cost(strain_size=6))
        return
    specs = [s.split(":") for s in a.run] if a.run else [(c, t) for t in TOLERANCES for c in ("smooth", "rough")]
    for case, tol in () if a.compare_only else specs:
        run_or_resume(case, tol)
    rows = [r for c in ("smooth", "rough") for t in sorted({t for _, t in specs} | set(TOLERANCES), key=float)
            for r in [compare(c, t)] if r is not None]
    write_rows(os.path.join(OUT, "runs.csv"), rows, COLUMNS)
    chart(rows)


if __name__ == "__main__":
    main()
