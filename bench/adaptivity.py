"""Points with the same history share one DEM run (material.similarity): both paper cases at a few
tolerances against the committed make paper runs and their chaotic spread (python -m
bench.adaptivity [--run CASE:TOL ...] [--compare-only]).

Runs (each resumable): runs/adaptivity-<case>-<tol>, the case file (cases/biaxial_<case>.toml) with
material.similarity = tol; their small files go to docs/adaptivity/<case>-<tol>/. Compared with
docs/paper/<case> (the make paper run: tolerance 0) as bench.paper_reference compares its pairs:
relative L2 over the curve, peak, stress at 10 %, bands; beside the chaotic spread (the twin against
the make paper run, docs/paper/reference.csv). Writes docs/adaptivity/runs.csv (a row a run),
docs/adaptivity/<run>/active_share.csv (the share of active points per step) and the chart
docs/adaptivity/chart.png. --reduced: the sweep on the reduced cases (REDUCED), reduced.csv;
--cost: the grid's time and memory at 512, 8192 and 100,000 points, similarity_cost.csv.
--triaxial: the reduced 3D triaxial (cases/triaxial_rough.toml, 128 RVEs) at TRIAXIAL_TOLERANCE
and its twin (k + 1 %) against its tolerance-0 run (make triaxial's runs/triaxial-rough, whose small
files are kept in docs/adaptivity/triaxial-0/): triaxial.csv. --footing: the refined footing to its
bearing capacity (cases/footing_nq.toml, 1299 RVEs) at FOOTING_TOLERANCES and a twin (k + 1 %)
against its committed tolerance-0 run (make footing-nq: docs/footing/nq, docs/footing/summary.json)
and the coarse footing's cost (make footing: docs/footing/timing.csv): footing.csv.
"""
import argparse
import csv
import glob
import json
import os
import subprocess
import sys

import numpy as np

from bench import triaxial_run
from bench.common import ROOT, band_input, gauss_points, write_rows
from multiscale import analysis, cases, report
from multiscale.run import read_summary

TOLERANCES = ("3e-4", "1e-3", "3e-3", "1e-2")
OUT = os.path.join("docs", "adaptivity")
COLUMNS = ["case", "tolerance", "files", "steps", "wall_s", "dem_steps_total", "dem_passes_per_step",
           "dem_work_ratio", "active_share_mean", "active_share_last", "transfers", "moves", "newton_iterations_mean",
           "carried_steps", "l2", "peak", "stress_at_10pc", "spread_l2", "l2_over_spread", "bands",
           "inclinations_deg"]


# the reduced cases: the paper cases' settings on 2 x 4 elements of 100-disk RVEs (32 points) to 3 %,
# each against its own tolerance-0 run and twin (k + 1 %): a denser sweep at a small cost
REDUCED = ["problem.nx=2", "problem.ny=4", "material.packing=rve/rve_100.yade.bin", "loading.target=0.03",
           "output.fields_every=0", "output.checkpoint_every=10"]
REDUCED_TOLERANCES = ("0", "twin", "3e-4", "1e-3", "3e-3", "1e-2")
# the twin: k = 5.2e4 against the case files' 5e4, one more DEM step per load step (52 against 51), a
# change with no physical meaning, larger than the paper's k + 1 % so that it moves every step's count
TWIN_K = 5.2e4
TRIAXIAL_TOLERANCE = "3e-4"  # the paper-size case's that stayed nearest its spread
TRIAXIAL_TWIN_K = 1.01e5  # cases/triaxial_rough.toml's k + 1 %
FOOTING_TOLERANCES = ("twin", "3e-4", "1e-3")
FOOTING_TWIN_K = 1.01e5  # cases/footing_nq.toml's k + 1 %, as the coarse footing's spread run
FOOTING_COLUMNS = ["tolerance", "files", "steps", "final_load", "wall_s", "dem_steps_total", "dem_work_ratio",
                   "dem_over_coarse", "active_share_mean", "active_share_last", "transfers",
                   "newton_iterations", "carried_steps", "l2", "ultimate_kpa", "ultimate", "band_cells"]


def run_dir(case, tol, reduced=False):
    return os.path.join("runs", f"adaptivity-{'reduced-' if reduced else ''}{case}-{tol}")


def run_or_resume(case, tol, reduced=False):
    """Run (or continue) a case at a tolerance ("twin": 0 with TWIN_K, reduced only); keep its small files."""
    out = run_dir(case, tol, reduced)
    cmd = [sys.executable, "-m", "multiscale", "run", f"cases/biaxial_{case}.toml", "--workers", "2"]
    cmd += ["--resume", out] if os.path.isfile(os.path.join(ROOT, out, "case.toml")) else ["--out", out]
    sets = list(REDUCED) if reduced else []
    sets += [f"material.dem_steps_per_strain={TWIN_K}"] if tol == "twin" else [f"material.similarity={tol}"]
    subprocess.run(cmd + [x for o in sets for x in ("--set", o)], cwd=ROOT, check=True)
    name = f"{'reduced-' if reduced else ''}{case}-{tol}"
    report.keep_run_files(os.path.join(ROOT, out), os.path.join(ROOT, OUT, name))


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
    states spread as a paper case's end: strains up to 10 %, stresses 0-4 p0, increments up to 0.1 %."""
    import time
    import tracemalloc
    from multiscale import similarity
    rows = []
    for n in sizes:
        rng = np.random.default_rng(n)
        strain = rng.uniform(-0.1, 0.1, (n, strain_size))
        stress = rng.uniform(-4e5, 0.0, (n, strain_size))
        increment = rng.uniform(-1e-3, 1e-3, (n, strain_size))
        p0, origin, eligible = np.full(n, 1e5), np.zeros(n, dtype=np.int64), np.ones(n, dtype=bool)
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            rep = similarity.groups(similarity.features(strain, stress, p0, increment), origin, 5e-4, eligible)
            best = min(best, time.perf_counter() - t0)
        tracemalloc.start()
        similarity.groups(similarity.features(strain, stress, p0, increment), origin, 5e-4, eligible)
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


def finished(case, tol, reduced=False):
    """The folder of a run that reached its target: its run folder where it is here, else its
    committed files; None."""
    name = f"{'reduced-' if reduced else ''}{case}-{tol}"
    for folder in (os.path.join(ROOT, run_dir(case, tol, reduced)), os.path.join(ROOT, OUT, name)):
        if report.finished_runs(((name, folder),)):
            target = cases.load(os.path.join(folder, "case.toml")).loading.target
            if analysis.load_curve(folder)[0][-1] >= target - 1e-9:
                return folder
    return None


def segments_total(folder, key):
    """A count over a run's segments (run_summary.json: the run and each resume), e.g. "transfers"."""
    return sum(seg.get(key, 0) for seg in read_summary(folder)["segments"])


def distances(folder, base, files):
    """A run against a base run (tolerance 0): cost, active share, and the curve's distances."""
    n = gauss_points(folder)
    rec, ref_rec = report.run_record(folder, n), report.run_record(base, n)
    curve, ref = analysis.load_curve(folder), analysis.load_curve(base)
    steps, ref_steps = (analysis.read_record(f)["dem_steps_total"] for f in (folder, base))
    common = min(len(steps), len(ref_steps))  # the DEM work over the steps both ran
    err = analysis.curve_errors(ref, curve)
    end = min(curve[0][-1], ref[0][-1])
    s_end = float(np.interp(end, *curve)) / float(np.interp(end, *ref)) - 1
    if os.path.isfile(os.path.join(folder, "gauss.h5")):
        os.makedirs(os.path.join(ROOT, files), exist_ok=True)
        write_rows(os.path.join(files, "active_share.csv"), [{"step": i + 1, "active_share": round(float(x), 4)}
                                                             for i, x in enumerate(analysis.active_share(folder))])
    with open(os.path.join(ROOT, files, "active_share.csv")) as f:
        share = np.array([float(r["active_share"]) for r in csv.DictReader(f)])
    return {"files": files, "steps": len(curve[0]), "wall_s": round(rec["wall_time_s"]),
            "dem_steps_total": int(rec["dem_steps_total"]), "dem_passes_per_step": round(rec["dem_passes_per_step"], 3),
            "dem_work_ratio": round(float(np.sum(steps[:common]) / np.sum(ref_steps[:common])), 4),
            "active_share_mean": round(float(share.mean()), 4), "active_share_last": round(float(share[-1]), 4),
            "transfers": segments_total(folder, "transfers"), "moves": segments_total(folder, "moves"),
            "newton_iterations_mean": round(rec["newton_iterations_mean"], 2), "carried_steps": rec["carried_steps"],
            "l2": round(err["l2"], 4), "peak": round(err["peak"], 4), "stress_at_end": round(s_end, 4)}


def compare(case, tol):
    """One row of runs.csv: a paper-size run against the make paper run (tolerance 0), or None."""
    folder, files = finished(case, tol), os.path.join(OUT, f"{case}-{tol}")
    if folder is None:
        return None
    base = os.path.join(ROOT, "docs", "paper", case)
    row = {"case": case, "tolerance": tol, **distances(folder, base, files)}
    row["stress_at_10pc"] = row.pop("stress_at_end")
    bands = bands_of(folder, os.path.join(ROOT, files, "bands.json"))
    ref_bands = json.load(open(os.path.join(base, "bands.json")))["inclinations_deg"]
    sp = spread(case)
    row.update(spread_l2=sp, l2_over_spread=round(row["l2"] / sp, 2), bands=f"{len(bands)} vs {len(ref_bands)}",
               inclinations_deg=" vs ".join(" ".join(f"{x:.0f}" for x in v) for v in (bands, ref_bands)))
    return row


def compare_reduced(case):
    """The reduced case's rows (reduced.csv): each tolerance and the twin against tolerance 0."""
    base = finished(case, "0", True)
    rows = [{"case": case, "tolerance": t, **distances(f, base, os.path.join(OUT, f"reduced-{case}-{t}"))}
            for t in REDUCED_TOLERANCES[1:] for f in [finished(case, t, True)] if f is not None and base]
    twin = [r for r in rows if r["tolerance"] == "twin"]
    for r in rows:
        r["l2_over_spread"] = round(r["l2"] / twin[0]["l2"], 2) if twin and twin[0]["l2"] > 0 else ""
    return rows


def triaxial_run_or_resume(tol, target=None):
    """Run (or continue) the reduced 3D triaxial at a tolerance ("twin": 0 at TRIAXIAL_TWIN_K) to
    target (the case's 10 % unless given: a later call may take it further); keep its small files."""
    out = os.path.join("runs", f"adaptivity-triaxial-{tol}")
    cmd = [sys.executable, "-m", "multiscale", "run", "cases/triaxial_rough.toml", "--workers", "2",
           "--set", f"material.dem_steps_per_strain={TRIAXIAL_TWIN_K}" if tol == "twin" else
           f"material.similarity={tol}"] + (["--set", f"loading.target={target}"] if target else [])
    cmd += ["--resume", out] if os.path.isfile(os.path.join(ROOT, out, "case.toml")) else ["--out", out]
    subprocess.run(cmd, cwd=ROOT, check=True)
    report.keep_run_files(os.path.join(ROOT, out), os.path.join(ROOT, OUT, f"triaxial-{tol}"))


def triaxial_row(tol):
    """A row of triaxial.csv: the reduced 3D triaxial at a tolerance (its run folder where it is here,
    else its kept files) against its tolerance-0 run, with the mobilised friction angle's RMS distance
    from tolerance 0's and the localisation at the last step."""
    base, files = os.path.join(OUT, "triaxial-0"), os.path.join(OUT, f"triaxial-{tol}")
    out = os.path.join("runs", f"adaptivity-triaxial-{tol}")
    folder = out if os.path.isfile(os.path.join(ROOT, out, "gauss.h5")) else files
    row = {"case": "triaxial", "tolerance": tol, **distances(os.path.join(ROOT, folder), os.path.join(ROOT, base), files)}
    row["stress_at_10pc"] = row.pop("stress_at_end")
    phi = [np.array([analysis.friction_angle(a, b) for a, b in zip(r["axial_stress"], r["lateral_stress"])])
           for r in (analysis.read_record(os.path.join(ROOT, f)) for f in (folder, base))]
    n = min(len(phi[0]), len(phi[1]))
    row["phi_rms_deg"] = round(float(np.sqrt(np.mean((phi[0][:n] - phi[1][:n]) ** 2))), 3)
    kept = os.path.join(ROOT, files, "localisation.json")  # at the last step, from the run's gauss.h5
    if os.path.isfile(os.path.join(ROOT, folder, "gauss.h5")):
        s = triaxial_run.summary(os.path.join(ROOT, folder))[0]
        with open(kept, "w") as f:
            json.dump({k: s[k] for k in ("localisation", "strain_share_middle_half")}, f, indent=1)
    with open(kept) as f:
        loc = json.load(f)
    row["band_plane_deg"] = round(loc["localisation"]["plane_inclination_deg"], 1)
    row["strain_share_middle_half"] = round(loc["strain_share_middle_half"], 3)
    return row


def footing_reference():
    """The refined footing at tolerance 0 to where it levelled off (docs/footing/summary.json's
    surcharge_nq, its curve and DEM steps from docs/footing/nq/load_settlement.csv) and the coarse
    footing's DEM steps (docs/footing/timing.csv, its committed run)."""
    with open(os.path.join(ROOT, "docs", "footing", "summary.json")) as f:
        ref = json.load(f)["surcharge_nq"]
    with open(os.path.join(ROOT, "docs", "footing", "nq", "load_settlement.csv"), newline="") as f:
        rows = list(csv.DictReader(f))[:ref["steps"]]
    per_step = {"settlement_ratio": np.array([float(r["settlement_ratio"]) for r in rows]),
                "bearing_pressure": np.array([1e3 * float(r["bearing_pressure_kpa"]) for r in rows]),
                "dem_steps_total": np.array([int(r["dem_steps"]) for r in rows])}
    with open(os.path.join(ROOT, "docs", "footing", "timing.csv"), newline="") as f:
        coarse = next(r for r in csv.DictReader(f) if r["run"].startswith("runs/footing (committed"))
    return ref, per_step, int(coarse["dem_steps_accepted_steps"])


def footing_run(tol):
    """Run (or continue) the refined footing at a tolerance ("twin": 0 at FOOTING_TWIN_K); keep its
    small files and the figures of where it levelled off (report.levelled_off, from its gauss.h5)."""
    out, files = os.path.join("runs", f"adaptivity-footing-{tol}"), os.path.join(OUT, f"footing-{tol}")
    cmd = [sys.executable, "-m", "multiscale", "run", "cases/footing_nq.toml", "--workers", "2", "--set",
           f"material.dem_steps_per_strain={FOOTING_TWIN_K}" if tol == "twin" else f"material.similarity={tol}"]
    cmd += ["--resume", out] if os.path.isfile(os.path.join(ROOT, out, "case.toml")) else ["--out", out]
    subprocess.run(cmd, cwd=ROOT, check=True)
    run = os.path.join(ROOT, out)
    report.keep_run_files(run, os.path.join(ROOT, files))
    rec = analysis.read_record(run)
    s, _ = report.levelled_off(run, rec, rec["settlement_ratio"], rec["bearing_pressure"])
    s.update(run=out, dem_steps_total=int(np.sum(rec["dem_steps_total"][:s["steps"]])),
             active_share=[round(float(x), 4) for x in analysis.active_share(run)[:s["steps"]]],
             transfers=segments_total(run, "transfers"))
    with open(os.path.join(ROOT, files, "footing.json"), "w") as f:
        json.dump(s, f, indent=1)


def footing_row(tol):
    """A row of footing.csv: the refined footing at a tolerance ("0": its committed run; others: the
    kept files of footing_run) to where it levelled off, against tolerance 0 and the coarse footing's cost."""
    ref, ref_rec, coarse_dem = footing_reference()
    if tol == "0":
        files, rec = os.path.join("docs", "footing", "nq"), ref_rec
        s = dict(ref, dem_steps_total=int(ref_rec["dem_steps_total"].sum()), active_share=[1.0], transfers=0)
    else:
        files = os.path.join(OUT, f"footing-{tol}")
        with open(os.path.join(ROOT, files, "footing.json")) as f:
            s = json.load(f)
        rec = analysis.read_record(os.path.join(ROOT, files))
    curve = (np.asarray(rec["settlement_ratio"][:s["steps"]]), np.asarray(rec["bearing_pressure"][:s["steps"]]))
    common = min(s["steps"], ref["steps"])  # the steps both ran (to where the first levelled off)
    work = float(np.sum(rec["dem_steps_total"][:common]) / np.sum(ref_rec["dem_steps_total"][:common]))
    l2 = analysis.curve_errors((ref_rec["settlement_ratio"], ref_rec["bearing_pressure"]), curve)["l2"]
    share = np.array(s["active_share"])
    return {"tolerance": tol, "files": files, "steps": s["steps"], "final_load": round(s["final_load"], 4),
            "wall_s": round(s["wall_time_s"]), "dem_steps_total": s["dem_steps_total"],
            "dem_work_ratio": round(work, 4), "dem_over_coarse": round(s["dem_steps_total"] / coarse_dem, 4),
            "active_share_mean": round(float(share.mean()), 4), "active_share_last": round(float(share[-1]), 4),
            "transfers": s["transfers"], "newton_iterations": s["newton_iterations"], "carried_steps": s["carried_steps"],
            "l2": round(l2, 4), "ultimate_kpa": round(s["ultimate"] / 1e3, 1),
            "ultimate": round(s["ultimate"] / ref["ultimate"] - 1, 4), "band_cells": s["band_cells"]}


def chart():
    """DEM work against the distance over the spread, from runs.csv, reduced.csv and footing.csv
    (those there are)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name, fill in (("reduced.csv", "none"), ("runs.csv", None)):
        path = os.path.join(ROOT, OUT, name)
        if not os.path.isfile(path):
            continue
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["tolerance"] != "twin" and r["l2_over_spread"]]
        for case, mark in (("smooth", "o"), ("rough", "s")):
            rs = [r for r in rows if r["case"] == case]
            x, y = [float(r["dem_work_ratio"]) for r in rs], [float(r["l2_over_spread"]) for r in rs]
            size = "2 x 4, 100 disks" if name == "reduced.csv" else "paper size"
            ax.scatter(x, y, marker=mark, facecolors=fill, edgecolors="C0" if case == "smooth" else "C1",
                       color=None if fill else ("C0" if case == "smooth" else "C1"), label=f"{case}, {size}")
            for r, xi, yi in zip(rs, x, y):
                ax.annotate(r["tolerance"], (xi, yi), fontsize=7, xytext=(3, 3), textcoords="offset points")
    path = os.path.join(ROOT, OUT, "footing.csv")
    if os.path.isfile(path):  # the refined footing: its distance over its twin's
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        twin = [float(r["l2"]) for r in rows if r["tolerance"] == "twin"]
        rs = [r for r in rows if r["tolerance"] not in ("0", "twin")]
        if twin and rs:
            x, y = [float(r["dem_work_ratio"]) for r in rs], [float(r["l2"]) / twin[0] for r in rs]
            ax.scatter(x, y, marker="^", color="C2", label="refined footing")
            for r, xi, yi in zip(rs, x, y):
                ax.annotate(r["tolerance"], (xi, yi), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.axhline(1.5, color="grey", ls="--", lw=0.8)
    ax.text(0.5, 1.6, "1.5 x the chaotic spread", fontsize=8, transform=ax.get_yaxis_transform())
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("DEM steps / the same case's at tolerance 0")
    ax.set_ylabel("L2 from tolerance 0 / the chaotic spread")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(os.path.join(ROOT, OUT, "chart.png"), dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", metavar="CASE:TOL", help="runs to make, e.g. rough:1e-3 "
                    f"(default: both cases at {', '.join(TOLERANCES)})")
    ap.add_argument("--compare-only", action="store_true", help="run nothing: compare the runs there are")
    ap.add_argument("--cost", action="store_true", help="run nothing: time the grid at 512, 8192, 100000 points")
    ap.add_argument("--reduced", action="store_true", help="the reduced cases (2 x 4 elements, 100-disk RVEs, to 3 %%) "
                    f"at {', '.join(REDUCED_TOLERANCES)}: docs/adaptivity/reduced.csv")
    ap.add_argument("--triaxial", nargs="*", metavar="TOL", help="the reduced 3D triaxial (128 RVEs) at each TOL "
                    f"(the committed: {TRIAXIAL_TOLERANCE}, twin: k + 1 %%) against its tolerance-0 run, then "
                    "docs/adaptivity/triaxial.csv from those there are")
    ap.add_argument("--target", type=float, help="with --triaxial: run it to this axial strain (a later call goes on)")
    ap.add_argument("--footing", nargs="*", metavar="TOL", help="the refined footing (1299 RVEs) at each TOL "
                    f"(the committed: {', '.join(FOOTING_TOLERANCES)}; twin: k + 1 %%), then docs/adaptivity/footing.csv "
                    "from those there are")
    a = ap.parse_args(argv)
    os.makedirs(os.path.join(ROOT, OUT), exist_ok=True)
    if a.footing is not None:
        for tol in () if a.compare_only else a.footing:
            footing_run(tol)
        runs = [os.path.basename(os.path.dirname(f))[len("footing-"):]
                for f in glob.glob(os.path.join(ROOT, OUT, "footing-*", "footing.json"))]
        rows = [footing_row(t) for t in ["0"] + sorted(runs, key=lambda t: -1.0 if t == "twin" else float(t))]
        write_rows(os.path.join(OUT, "footing.csv"), rows, FOOTING_COLUMNS)
        chart()
        return
    if a.triaxial is not None:
        for tol in () if a.compare_only else a.triaxial:
            triaxial_run_or_resume(tol, a.target)
        if os.path.isfile(os.path.join(ROOT, "runs", "triaxial-rough", "case.toml")):  # tolerance 0: make triaxial's
            report.keep_run_files(os.path.join(ROOT, "runs", "triaxial-rough"), os.path.join(ROOT, OUT, "triaxial-0"))
        rows = [triaxial_row(t) for t in ("twin", TRIAXIAL_TOLERANCE) if os.path.isdir(os.path.join(ROOT, OUT, f"triaxial-{t}"))]
        twin = [r for r in rows if r["tolerance"] == "twin"]
        for r in rows:
            r["l2_over_spread"] = round(r["l2"] / twin[0]["l2"], 2) if twin else ""
        write_rows(os.path.join(OUT, "triaxial.csv"), rows)
        return
    if a.cost:
        write_rows(os.path.join(OUT, "similarity_cost.csv"), similarity_cost() + similarity_cost(strain_size=6))
        return
    if a.reduced:
        for case in () if a.compare_only else ("rough", "smooth"):
            for tol in REDUCED_TOLERANCES:
                run_or_resume(case, tol, reduced=True)
        write_rows(os.path.join(OUT, "reduced.csv"), compare_reduced("smooth") + compare_reduced("rough"))
        chart()
        return
    specs = [s.split(":") for s in a.run] if a.run else [(c, t) for t in TOLERANCES for c in ("smooth", "rough")]
    for case, tol in () if a.compare_only else specs:
        run_or_resume(case, tol)
    rows = [r for c in ("smooth", "rough") for t in sorted({t for _, t in specs} | set(TOLERANCES), key=float)
            for r in [compare(c, t)] if r is not None]
    write_rows(os.path.join(OUT, "runs.csv"), rows, COLUMNS)
    chart()


if __name__ == "__main__":
    main()
