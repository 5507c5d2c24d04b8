"""The reduced 3D triaxial run with RVEs (make triaxial, cases/triaxial_rough.toml) -> docs/triaxial/
(docs/triaxial.md).

From the run folder: the axial and lateral stress and the volumetric strain along the axial
strain (curve.csv), the mobilised friction angle against the pure-DEM element test of the same
packing (bench.triaxial_rate's reference) before the peak, the cost (DEM passes per step,
iterations, carried steps, wall time) and the localisation at the last step: the Gauss points of
the top decile of accumulated deviatoric strain, their principal spreads (a plane band has one far
smaller than the others) and, where one is, the inclination of its normal; the strain's share in
the middle half of the height against the quarters next to the platens. Figures: curve.png and
strain.png (the deformed specimen's Gauss points coloured by accumulated deviatoric strain).

    python -m bench.triaxial_run [--run runs/triaxial-rough] [--out docs/triaxial]
"""
import argparse
import csv
import json
import os
import re
import sys

import numpy as np

from bench.triaxial_rate import element_curve, friction, gap
from multiscale import analysis, cases, report
from multiscale.plots import plt
from multiscale.run import read_summary

PRE_PEAK = 0.02  # the strain over which the pre-peak response is compared with the element test
FEM_SCALE = "docs/triaxial/fem_scale.json"  # the serial FEM's Newton iteration by size (bench.fem_scale)


def localisation(coords, strain):
    """The top decile's principal spreads (standard deviations, largest first), the inclination
    (deg) from the horizontal of the plane through them (normal: the smallest spread's axis), the
    largest spread's axis from the vertical, and its centroid's height over the specimen's."""
    top = strain >= np.percentile(strain, 90)
    pts = coords[top] - coords[top].mean(axis=0)
    values, vectors = np.linalg.eigh(np.cov(pts.T))
    normal, longest = vectors[:, 0], vectors[:, -1]
    return {"points": int(top.sum()), "spreads_m": [float(v) for v in np.sqrt(np.maximum(values[::-1], 0))],
            "plane_inclination_deg": float(np.degrees(np.arccos(abs(normal[2])))),
            "longest_from_vertical_deg": float(np.degrees(np.arccos(abs(longest[2])))),
            "centroid_z_over_h": float((coords[top, 2].mean() - coords[:, 2].min()) / np.ptp(coords[:, 2]))}


def start_residual(run_dir):
    """The start's free residual relative to the internal force, as run.log says it (None if not)."""
    with open(os.path.join(run_dir, "run.log")) as f:
        m = re.search(r"initial state: free residual \S+ \((\S+) of the internal force", f.read())
    return float(m.group(1)) if m else None


def loose_points(run_dir, last):
    """When points lost their confinement (loose) and where they are at the end: the share of them
    in the middle half of the height and in the outer half of the cross-section."""
    loose = analysis.gauss_series(run_dir, "loose").astype(bool)
    count = loose.sum(axis=1)
    at_end = loose[-1]
    c = last["coordinates"]
    z, r = c[:, 2], np.max(np.abs(c[:, :2] - c[:, :2].mean(axis=0)), axis=1)
    h0, h1 = z.min(), z.max()
    middle = (z > h0 + 0.25 * (h1 - h0)) & (z < h1 - 0.25 * (h1 - h0))
    outer = r > 0.5 * r.max()
    first = int(np.argmax(count > 0)) + 1 if count.any() else None
    return {"loose_first_step": first, "loose_points_max": int(count.max()), "loose_points_at_end": int(at_end.sum()),
            "loose_at_end_in_middle_half": int((at_end & middle).sum()),
            "loose_at_end_in_outer_half": int((at_end & outer).sum())}


def projection(s, run_dir, steps=100):
    """Wall hours of 100 steps from this run's measured worker time per RVE and step (its trials'
    seconds summed over the workers: DEM steps, eq. (1), messages) dealt evenly over the cores, plus
    the serial FEM's Newton correction at that size (bench.fem_scale) times this run's iterations
    per step: the 4 x 4 x 8 run here, and the original's 8,192 RVEs on 16, 80 and 1,000 cores."""
    segments = read_summary(run_dir)["segments"]
    per = sum(g["trial_seconds"] for g in segments) / (s["rves"] * s["steps"])
    with open(FEM_SCALE) as f:
        fem = {r["hexahedra"]: r["newton_correction_s"] for r in json.load(f)["sizes"]}
    iterations = s["newton_iterations_mean"]
    out = {"worker_seconds_per_rve_step": per, "newton_iterations_per_step": iterations, "hours_100_steps": {},
           "serial_fem_hours_8192": steps * fem["8x8x16"] * iterations / 3600}
    for label, rves, cores, size in (("1024 RVEs on 2 cores", 1024, 2, "4x4x8"), ("8192 RVEs on 16 cores", 8192, 16, "8x8x16"),
                                     ("8192 RVEs on 80 cores", 8192, 80, "8x8x16"),
                                     ("8192 RVEs on 1000 cores", 8192, 1000, "8x8x16")):
        out["hours_100_steps"][label] = steps * (per * rves / cores + fem[size] * iterations) / 3600
    return out


def summary(run_dir):
    case = cases.load(os.path.join(run_dir, "case.toml"))
    rec = analysis.read_record(run_dir)
    x = np.abs(rec["axial_strain"])
    # as a laboratory test reports it: the platen stress against the cell pressure (the volume's mean
    # lateral stress is above it, near the rough platens)
    phi = friction(rec["axial_stress"], np.full_like(x, case.problem.confining_pressure))
    g = analysis.load_gauss(run_dir)
    n = len(g["shear_strain"])
    passes = report.dem_passes(run_dir, n, rec["dem_steps_total"])
    ex, ephi = element_curve()
    pre = x <= PRE_PEAK + 1e-12
    coords, strain = g["coordinates"], g["shear_strain"]
    z = coords[:, 2]
    h0, h1 = z.min(), z.max()
    middle = (z > h0 + 0.25 * (h1 - h0)) & (z < h1 - 0.25 * (h1 - h0))
    peak = int(np.argmax(phi))
    at10 = int(np.argmin(np.abs(x - 0.1)))
    with open(os.path.join(case.material.packing + ".json")) as f:
        spheres = json.load(f)["parameters"]["particles"]
    active = analysis.active_share(run_dir)  # material.similarity's share of points with a DEM of their own
    return {"run": os.path.relpath(run_dir), "rves": n, "spheres_per_rve": spheres,
            "dem_steps_per_strain": case.material.dem_steps_per_strain, "similarity": case.material.similarity,
            "active_share_mean": float(active.mean()), "active_share_last": float(active[-1]),
            "final_axial_strain": float(x[-1]), "steps": int(len(x)),
            "peak_axial_stress": float(-rec["axial_stress"][peak]), "axial_strain_at_peak": float(x[peak]),
            "phi_peak_deg": float(phi[peak]),
            "axial_stress_at_10pc": float(-rec["axial_stress"][at10]) if x[-1] >= 0.1 - 1e-9 else None,
            "phi_at_end_deg": float(phi[-1]), "volumetric_strain_at_end": float(rec["volumetric_strain"][-1]),
            "mean_lateral_stress_at_end": float(-rec["lateral_stress"][-1]),
            "pre_peak_to_element_rms_deg": gap(x[pre], phi[pre], ex, ephi)[1],
            "pre_peak_to_element_max_deg": gap(x[pre], phi[pre], ex, ephi)[0],
            "element_phi_peak_deg": float(ephi.max()),
            "passes_per_step": float(np.mean(passes)), "newton_iterations": int(np.sum(rec["newton_iterations"])),
            "newton_iterations_mean": float(np.mean(rec["newton_iterations"])),
            "carried_steps": int(np.sum(rec["carried"])), "cutbacks": int(np.sum(rec["cutbacks"])),
            "start_residual_relative": start_residual(run_dir),
            "residual_median": float(np.median(rec["residual"])), "residual_max": float(np.max(rec["residual"])),
            "wall_time_s": float(np.sum(rec["wall_time_s"])), "resumes": len(read_summary(run_dir).get("resumes", [])),
            "localisation": localisation(coords, strain),
            "strain_share_middle_half": float(strain[middle].sum() / strain.sum()),
            **loose_points(run_dir, g),
            "points_middle_half": int(middle.sum())}, (rec, x, phi, ex, ephi, coords, strain)


def figures(out, s, data):
    rec, x, phi, ex, ephi, coords, strain = data
    with open(os.path.join(out, "curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["axial_strain", "axial_stress_kpa", "lateral_stress_kpa", "volumetric_strain", "phi_deg",
                    "newton_iterations", "dem_steps", "wall_time_s"])
        for row in zip(x, -rec["axial_stress"] / 1e3, -rec["lateral_stress"] / 1e3, rec["volumetric_strain"], phi,
                       rec["newton_iterations"], rec["dem_steps_total"], rec["wall_time_s"]):
            w.writerow([f"{row[0]:.6g}", f"{row[1]:.6g}", f"{row[2]:.6g}", f"{row[3]:.6g}", f"{row[4]:.4f}",
                        int(row[5]), int(row[6]), f"{row[7]:.3g}"])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2))
    a.plot(100 * ex, ephi, "k-", lw=2, label="pure DEM element test, one RVE")
    a.plot(100 * x, phi, label=f"FEM x DEM, {s['rves']} RVEs, rough platens")
    a.set_xlabel("axial strain (%)")
    a.set_ylabel("mobilised friction angle (deg)")
    a.set_ylim(0, 35)
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.plot(100 * x, 100 * rec["volumetric_strain"])
    b.set_xlabel("axial strain (%)")
    b.set_ylabel("volumetric strain (%, dilation positive)")
    b.grid(alpha=0.3)
    fig.suptitle("Triaxial compression at 100 kPa, 1,000-sphere RVEs", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "curve.png"), dpi=120)
    plt.close(fig)
    fig = plt.figure(figsize=(10, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    sc = ax.scatter(*coords.T, c=strain, cmap="jet", s=30, vmin=0, vmax=float(np.percentile(strain, 99)))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 2))
    side = fig.add_subplot(1, 2, 2)
    order = np.argsort(strain)  # the largest drawn last, on top
    side.scatter(coords[order, 0], coords[order, 2], c=strain[order], cmap="jet", s=40, vmin=0,
                 vmax=float(np.percentile(strain, 99)))
    side.set_aspect("equal")
    side.set_xlabel("x (m)")
    side.set_ylabel("z (m)")
    side.set_title("seen along y", fontsize=9)
    fig.colorbar(sc, ax=[ax, side], label="accumulated deviatoric strain", shrink=0.8)
    fig.suptitle(f"Gauss points of the deformed specimen at {100 * s['final_axial_strain']:.1f} % axial strain", fontsize=10)
    fig.savefig(os.path.join(out, "strain.png"), dpi=120)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", default="runs/triaxial-rough")
    p.add_argument("--out", default="docs/triaxial")
    args = p.parse_args(argv)
    if not os.path.isfile(os.path.join(args.run, "case.toml")):
        sys.exit(f"bench.triaxial_run: {args.run} holds no run (make triaxial)")
    s, data = summary(args.run)
    s["projection"] = projection(s, args.run)
    os.makedirs(args.out, exist_ok=True)
    figures(args.out, s, data)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(s, f, indent=1)
    print(json.dumps(s, indent=1))


if __name__ == "__main__":
    main()
