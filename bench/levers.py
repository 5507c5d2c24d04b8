"""The paper cases' speed levers, one at a time, on a reduced case (python -m bench.levers).

The smooth paper case (cases/biaxial_smooth.toml, 400-disk RVEs, k = 1e5, 1e-3 per step) on
2 x 4 elements (32 RVEs) to 10 %: each variant changes the committed settings by the overrides
below. Cost: DEM passes per step (one pass = every RVE once through a nominal step) and Newton
iterations; accuracy: relative L2 distance of the platen curve from the variant named "reference".
Writes docs/speed_accuracy/levers.csv (a variant not run this time keeps its row). Each variant's folder under runs/levers is reused if done
(delete it to re-run). Wall times are only comparable between variants run alone on the machine.
"""
import argparse
import csv
import os

import numpy as np

from bench.speed_accuracy import finished, merged, run_variant, variant_folder, write_csv
from multiscale import analysis, report

BASE = ["problem.nx=2", "problem.ny=4"]
STEP_TANGENT = ["material.tangent=perturbation", "material.tangent_refresh=step"]
# before: the paper cases' settings before the levers (no predictor; 1000 relaxation steps at
# most, a limit no RVE of these runs reached); predictor: the committed settings;
# pstep: the perturbation tangent probed once per step (material.tangent_refresh = "step")
RELAX = ["material.max_relax_steps=1000"]
VARIANTS = {
    "before": ["newton.predictor=none"] + RELAX,
    "predictor": RELAX,
    "predictor_pstep": RELAX + STEP_TANGENT,
    # inertial: each RVE's DEM steps per unit strain by its mean stress (material.strain_rate)
    "inertial": RELAX + ["material.strain_rate=inertial"],
    "inertial_again": RELAX + ["material.strain_rate=inertial"],  # the same run on today's code and machine
    # the chaotic spread: k 1 % higher, a change with no physical meaning
    "predictor_k+1%": RELAX + ["material.dem_steps_per_strain=1.01e5"],
    "inertial_k+1%": RELAX + ["material.strain_rate=inertial", "material.dem_steps_per_strain=1.01e5"],
    # the inertial rate with k = 7e4 at p0: I = 7e-4 instead of 5e-4, still under 1e-3
    "inertial_k7e4": RELAX + ["material.strain_rate=inertial", "material.dem_steps_per_strain=7e4"],
    # longer Newton corrections: min_dem_steps strained steps (+1 at rest) instead of 2
    "inertial_corr5": RELAX + ["material.strain_rate=inertial", "material.min_dem_steps=5"],
    "inertial_corr10": RELAX + ["material.strain_rate=inertial", "material.min_dem_steps=10"],
    # an iterate under residual_rtol (1e-2) is taken even while its correction still moves it
    "inertial_in_balance": RELAX + ["material.strain_rate=inertial", "newton.accept_in_balance=true"],
    "inertial_in_balance_k+1%": RELAX + ["material.strain_rate=inertial", "newton.accept_in_balance=true",
                                         "material.dem_steps_per_strain=1.01e5"],
    # plain Newton corrections: Aitken's factor fitted on noisy residuals before the peak
    "inertial_plain": RELAX + ["material.strain_rate=inertial", "newton.acceleration=none"],
    # a looser quasi-static check: an RVE relaxes after a trial only while its unbalanced-force ratio
    # is above 0.1 (the paper cases: 0.05)
    "inertial_unbalanced0.1": RELAX + ["material.strain_rate=inertial", "material.max_unbalanced=0.1"],
    "inertial_unbalanced0.1_k+1%": RELAX + ["material.strain_rate=inertial", "material.max_unbalanced=0.1",
                                            "material.dem_steps_per_strain=1.01e5"],
    "predictor_pstep_residual": RELAX + STEP_TANGENT + ["newton.criterion=residual", "newton.residual_cap=0.1"],
    "reference": ["material.trial_mode=rollback", "material.tangent=perturbation", "loading.increment=5e-4",
                  "newton.displacement_rtol=5e-3", "newton.carry_after=16"],
}
COLUMNS = ["variant", "overrides", "status", "wall_s", "steps", "dem_passes_per_step", "newton_iterations_mean",
           "newton_iterations_post_peak", "carried_steps", "cutbacks", "residual_median_post_peak", "residual_max",
           "peak_kpa", "stress_at_10pc_kpa", "l2_vs_reference", "peak_vs_reference", "l2_vs_predictor",
           "peak_vs_predictor", "at_10pc_vs_predictor"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/levers")
    ap.add_argument("--only", action="append", help="run only these variants (by name)")
    ap.add_argument("--csv", default="docs/speed_accuracy/levers.csv")
    a = ap.parse_args(argv)
    names = a.only or list(VARIANTS)
    runs = {n: run_variant(n, VARIANTS[n], a.out, "cases/biaxial_smooth.toml", base=BASE) for n in names}
    ref_curve, base_curve = (finished_curve(a.out, n) for n in ("reference", "predictor"))
    rows = []
    for n, (folder, status, wall) in runs.items():
        row = {"variant": n, "overrides": " ".join(VARIANTS[n]), "status": status, "wall_s": round(wall, 1)}
        if os.path.isfile(os.path.join(folder, "platen.csv")):
            e, s = analysis.platen_curve(folder)
            r = report.run_record(folder, 32)
            row.update(steps=len(e), dem_passes_per_step=round(r["dem_passes_per_step"], 3),
                       newton_iterations_mean=round(r["newton_iterations_mean"], 2),
                       newton_iterations_post_peak=round(r["newton_iterations_post_peak"], 2),
                       carried_steps=r["carried_steps"], cutbacks=r["cutbacks_total"],
                       residual_median_post_peak=f"{r['residual_median_post_peak']:.3g}",
                       residual_max=f"{r['residual_max']:.3g}", peak_kpa=round(s.max() / 1e3, 1))
            reached = e[-1] >= 0.1 - 1e-9  # a stopped run has no stress at 10 %
            if reached:
                row["stress_at_10pc_kpa"] = round(float(np.interp(0.1, e, s)) / 1e3, 1)
            if ref_curve is not None and n != "reference":
                err = analysis.curve_errors(ref_curve, (e, s))
                row["l2_vs_reference"], row["peak_vs_reference"] = round(err["l2"], 4), round(err["peak"], 4)
            if base_curve is not None and n != "predictor":
                err = analysis.curve_errors(base_curve, (e, s))
                row.update(l2_vs_predictor=round(err["l2"], 4), peak_vs_predictor=round(err["peak"], 4))
                if reached:
                    at = float(np.interp(0.1, e, s)) / float(np.interp(0.1, *base_curve)) - 1
                    row["at_10pc_vs_predictor"] = round(at, 4)
        rows.append(row)
        print(", ".join(f"{k} {row.get(k, '')}" for k in COLUMNS))
    os.makedirs(os.path.dirname(a.csv), exist_ok=True)
    write_csv(a.csv, COLUMNS, merged(a.csv, rows))


def finished_curve(out_root, name):
    """The platen curve of a variant that ran to its end (run this time or before), or None."""
    folder = variant_folder(out_root, name)
    ran = finished(folder)
    return analysis.platen_curve(folder) if ran and ran[0] == "ok" else None


if __name__ == "__main__":
    main()
