"""Is the drop at the band's onset a snap-back of the specimen or a collapse inside the band's RVEs?

From a run's last checkpoint (just before the drop) two experiments, each from that same state:
- hold: the platen stays where it is; every hold step is iterated to balance (residual under
  --tolerance, nothing carried). A specimen on a stable softening branch settles at once and then
  holds its stress; one whose band RVEs collapse at fixed strain keeps losing stress hold after hold,
  with RVEs relaxing (DEM steps at zero strain rate) in every one.
- load: loading goes on at the case's step with every step iterated to balance (no carried
  imbalance, cut-backs allowed). If the drop is a snap-back, displacement control finds no balanced
  state past the turning point at any cut-back; if it is a softening the quasi-static DEM can follow,
  the balanced steps trace it.

The committed experiments (docs/paper/descent/, each hold.csv copied from its run folder):
    python -m multiscale run cases/biaxial_smooth.toml --workers 2 --set loading.target=0.026 \
        --set output.fields_every=0 --set material.max_unbalanced=0.05 --set material.dem_steps_per_strain=1e5 \
        --set newton.accept_stalled=false --out runs/hold/smooth-base
(the settings of the run they start from, docs/paper/smooth-check0.05; the case files have the check
at 0.1, k = 7e4 and accept_stalled since)
    python -m bench.descent_hold runs/hold/smooth-base --holds 8 --load-steps 14 --out runs/hold/smooth-tol1e-2
    python -m bench.descent_hold runs/hold/smooth-base --holds 0 --load-steps 40 --increment 1.25e-4 \
        --tolerance 3e-2 --out runs/hold/smooth-tol3e-2-h1.25e-4      (and 56 steps of 6.25e-5)
    python -m bench.descent_hold runs/hold/smooth-base --holds 0 --load-steps 6 --increment 1.25e-4 \
        --tolerance 3e-2 --out runs/hold/mid --save
    python -m bench.descent_hold runs/hold/mid --holds 12 --load-steps 0 --increment 1.25e-4 --tolerance 3e-2 \
        --out runs/hold/mid-hold
    python -m bench.descent_hold runs/hold/smooth-base --holds 6 --load-steps 0 --tolerance 3e-2 \
        --min-dem-steps 500 --out runs/hold/long-hold-2.6      (stopped after 2 holds; hold.csv from its log)
    python -m bench.descent_hold --figure
"""
import argparse
import csv
import dataclasses
import logging
import os
import shutil
import time

import numpy as np

from multiscale import cases, checkpoint, run, solver
from multiscale.tensors import shear_strain

HOLD = 1e-12  # the load-parameter increment of a hold step: the platen stays (to 1e-16 of the height)
FIELDS = ["experiment", "step", "axial_strain", "platen_kpa", "converged", "iterations", "cutbacks", "residual",
          "dem_steps_per_rve", "rves_over_1000_dem_steps", "max_unbalanced", "band_gps", "max_shear_increment", "reason",
          "wall_s"]


def strict(newton, tolerance, max_iterations):
    """The case's Newton settings with every step iterated to balance: nothing carried."""
    return dataclasses.replace(newton, criterion="residual", residual_rtol=tolerance, residual_cap=tolerance,
                               carry_imbalance=False, max_iterations=max_iterations)


class Counting:
    """The material, with each Gauss point's DEM steps summed over the trials of a step."""

    def __init__(self, material):
        self.material, self.steps = material, np.zeros(0, dtype=np.int64)

    def __getattr__(self, name):
        return getattr(self.material, name)

    def evaluate(self, strain_increment):
        out = self.material.evaluate(strain_increment)
        d = self.material.diagnostics["dem_steps"]
        self.steps = d.copy() if self.steps.size == 0 else self.steps + d
        return out

    def rollback(self):
        self.steps = np.zeros(0, dtype=np.int64)
        return self.material.rollback()


def row(experiment, problem, model, material, state, result, strain_before, nominal, t0, cutbacks=0, platen=None):
    if platen is None:
        platen = problem.record(model, result.stress, state.load)["platen_stress"] if result.converged else np.nan
    gamma = shear_strain(state.strain) - shear_strain(strain_before)
    steps = material.steps if material.steps.size else np.zeros(model.n_points)
    unbalanced = (material.diagnostics or {}).get("unbalanced")
    return {"experiment": experiment, "step": state.step, "axial_strain": round(state.load, 9),
            "platen_kpa": round(-platen / 1e3, 3), "converged": int(result.converged),
            "iterations": result.iterations, "cutbacks": cutbacks, "residual": round(result.residual, 5),
            "dem_steps_per_rve": round(result.dem_steps / model.n_points, 1),
            "rves_over_1000_dem_steps": int(np.sum(steps > 1000)),
            "max_unbalanced": round(float(np.max(unbalanced)), 4) if unbalanced is not None else np.nan,
            "band_gps": int(np.sum(gamma > 3 * nominal)), "max_shear_increment": round(float(np.max(gamma)), 6),
            "reason": result.reason, "wall_s": round(time.time() - t0, 1)}


def hold(problem, model, material, state, settings, n, nominal, log):
    rows = []
    for _ in range(n):
        t0, before = time.time(), state.strain.copy()
        result = solver.newton_step(model, material, HOLD, settings, nominal=nominal, previous=state.residual,
                                    load=state.load)
        if result.converged:
            solver.commit(model, material, state, result, HOLD)
        rows.append(row("hold", problem, model, material, state, result, before, nominal, t0))
        log(rows[-1])
        if not result.converged:
            break
    return rows


def load(problem, model, material, state, settings, n, nominal, log):
    """Load steps by solver.run (its cut-backs and regrowth), each iterated to balance."""
    rows = []
    for _ in range(n):
        t0, before = time.time(), state.strain.copy()
        try:
            solver.run(problem, model, material, settings, nominal, n_steps=state.step + 1, state=state)
        except solver.ConvergenceError as exc:
            result = solver.StepResult(False, settings.max_iterations, np.nan, 0, reason=str(exc))
            rows.append(row("load", problem, model, material, state, result, before, nominal, t0, settings.max_cutbacks))
            log(rows[-1])
            break
        rec = state.records[-1]
        result = solver.StepResult(True, rec["newton_iterations"], rec["residual"], rec["dem_steps_total"])
        rows.append(row("load", problem, model, material, state, result, before, nominal, t0, rec["cutbacks"],
                        platen=rec["platen_stress"]))
        log(rows[-1])
    return rows


COMMITTED = "docs/paper/descent"  # one folder per experiment, each with its hold.csv
RUNS = ("docs/paper/smooth-check0.05", "docs/paper/smooth-reference", "docs/paper/smooth-refine")


def figure(folder=COMMITTED, runs=RUNS):
    """folder/drop.png: the platen curves of the experiments (every converged row of each
    hold.csv, from its start row) beside whole runs (platen.csv), over the strains of the drop."""
    from multiscale import plots
    curves = []
    for path in runs:
        d = plots.read_csv(os.path.join(path, "platen.csv"))
        curves.append((os.path.relpath(path, "docs/paper"), d["axial_strain"], -d["platen_stress"]))
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name, "hold.csv")
        if os.path.isfile(path):
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if r["converged"] == "1"]
            starts = [i for i, r in enumerate(rows) if r["experiment"] == "start"] + [len(rows)]
            for a, b in zip(starts[:-1], starts[1:]):  # one curve per experiment, from its start row
                part = rows[a:b]
                label = f"{name} ({part[-1]['experiment']})"
                curves.append((label, np.array([float(r["axial_strain"]) for r in part]),
                               np.array([1e3 * float(r["platen_kpa"]) for r in part])))
    return plots.plot_platen_curves(curves, os.path.join(folder, "drop.png"),
                                    "The drop at the band's onset, smooth platens", xlim=(2.0, 4.0))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", nargs="?", help="a run folder whose last checkpoint is the state to start from")
    ap.add_argument("--figure", action="store_true", help=f"only redraw {COMMITTED}/drop.png from the committed files")
    ap.add_argument("--holds", type=int, default=8)
    ap.add_argument("--load-steps", type=int, default=12)
    ap.add_argument("--tolerance", type=float, default=1e-2, help="relative residual every step must reach")
    ap.add_argument("--max-iterations", type=int, default=40)
    ap.add_argument("--increment", type=float, default=0.0, help="load step of the load experiment (default the case's)")
    ap.add_argument("--min-dem-steps", type=int, default=0,
                    help="DEM steps every RVE takes per trial at least (a hold's DEM time; default the case's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", help="folder for hold.csv")
    ap.add_argument("--save", action="store_true",
                    help="checkpoint the load experiment's last state into OUT, a run folder to start from again")
    a = ap.parse_args(argv)
    if a.figure:
        print(figure())
        return
    if not (a.run_dir and a.out):
        ap.error("give a run folder and --out (or --figure)")
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    case = cases.load(os.path.join(a.run_dir, "case.toml"))
    case = dataclasses.replace(case, material=dataclasses.replace(
        case.material, workers=a.workers, min_dem_steps=a.min_dem_steps or case.material.min_dem_steps))
    path = checkpoint.latest_checkpoint(os.path.join(a.run_dir, "checkpoint"))
    nominal = a.increment or case.loading.increment
    problem, model = run.build_problem(case)
    material = Counting(run.build_material(case, problem, model.n_points))
    rows = []
    try:
        for name, n, experiment, predictor in (("hold", a.holds, hold, "none"), ("load", a.load_steps, load, "previous")):
            if n <= 0:
                continue
            state = checkpoint.load_checkpoint(path, model, material.material)
            state.step_size = min(state.step_size, nominal)
            start = solver.StepResult(True, 0, state.records[-1]["residual"], 0)
            rows.append(row("start", problem, model, material, state, start, state.strain, nominal, time.time(),
                            platen=state.records[-1]["platen_stress"]))
            print(f"{name}: from {os.path.relpath(path)} (step {state.step}, axial strain {state.load:.4f})", flush=True)
            settings = dataclasses.replace(strict(case.newton, a.tolerance, a.max_iterations), predictor=predictor)
            rows += experiment(problem, model, material, state, settings, n, nominal,
                               lambda r: print("  ".join(f"{k} {r[k]}" for k in FIELDS[1:-2]), flush=True))
        if a.save and rows:
            checkpoint.save_checkpoint(os.path.join(a.out, "checkpoint"), model, material.material, state)
            shutil.copy(os.path.join(a.run_dir, "case.toml"), os.path.join(a.out, "case.toml"))
    finally:
        material.close()
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "hold.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, FIELDS)
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
