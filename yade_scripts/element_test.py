"""Pure-DEM drained biaxial element test of one RVE (the reference curve of the paper's Fig. 2).

Axial (y) compression in increments of every/10, each applied over
ceil(dem_steps_per_strain * |increment|) DEM steps like a FEM trial; the
lateral (x) increment of each is chosen with the RVE's tangent so that the
lateral stress returns to ``confining`` (drained, constant cell pressure), and
followed by up to three purely lateral corrections while it is more than 0.5 % off.

    python -m yade_scripts.element_test --packing rve/rve_400.yade.bin --out runs/rve-biaxial
"""
import argparse
import csv
import json
import math
import os
import sys
import time

from multiscale import cases
from yade_scripts import dem
from yade_scripts.dem import O

LATERAL_TOLERANCE = 0.005  # relative; lateral corrections stop below it

COLUMNS = ["axial_strain", "axial_stress", "lateral_stress", "volumetric_strain", "void_ratio", "coordination", "steps"]


def run(packing, out, target=0.1, confining=1e5, dem_steps_per_strain=1e5, every=0.001, log=print):
    cases.element_test(dict(target=target, confining=confining, dem_steps_per_strain=dem_steps_per_strain,
                            every=every))  # the one validator; CaseError (a ValueError) names the key
    O.load(packing)
    h0 = O.cell.hSize
    area0 = dem.cell_area()
    os.makedirs(out, exist_ok=True)
    rows, steps, t0 = [], 0, time.time()
    d_axial = -every / 10  # ten strain-controlled increments per recorded row

    def record():
        s = dem.stress()
        coord, _ = dem.coordination()
        rows.append([1 - O.cell.hSize[1, 1] / h0[1, 1], s[1], s[0], dem.cell_area() / area0 - 1,
                     dem.void_ratio(), coord, steps])

    record()
    while rows[-1][0] < target - 1e-12:
        for _ in range(10):
            # drained: the lateral increment aims the lateral stress back at -confining,
            # predicted with the RVE's own tangent (the same mixed control a FEM point sees)
            s, T = dem.stress_and_tangent_yade()
            d_lat = (-confining - s[0] - T[0, 1] * d_axial) / T[0, 0]
            steps += dem.apply_strain([d_lat, d_axial, 0.0], dem_steps_per_strain, 2)
            # the elastic tangent overestimates a yielding packing: correct what is left
            for _ in range(3):
                s, T = dem.stress_and_tangent_yade()
                if abs(s[0] + confining) < LATERAL_TOLERANCE * confining:
                    break
                steps += dem.apply_strain([(-confining - s[0]) / T[0, 0], 0.0, 0.0], dem_steps_per_strain, 2)
        record()
        if len(rows) % 20 == 0:
            r = rows[-1]
            log(f"  axial strain {r[0]:.4f}: axial {r[1]:.4g} Pa, lateral {r[2]:.4g} Pa, "
                f"e={r[4]:.4f} ({time.time() - t0:.0f} s)")
    path = os.path.join(out, "element_test.csv")
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    peak = min(rows, key=lambda r: r[1])
    final = rows[-1]
    summary = {
        "packing": os.path.relpath(os.path.abspath(packing)),  # relative to the working directory (the project root)
        "confining": confining, "dem_steps_per_strain": dem_steps_per_strain,
        "peak_axial_stress": peak[1], "peak_axial_strain": peak[0], "axial_stress_at_end": final[1],
        "axial_strain_at_end": final[0], "lateral_stress_mean": sum(r[2] for r in rows) / len(rows),
        "dem_steps": steps, "seconds": time.time() - t0, "yade_version": dem.YADE_VERSION,
        "peak_friction_angle_deg": math.degrees(math.asin((peak[1] - peak[2]) / (peak[1] + peak[2]))),
        "max_dilatancy_angle_deg": _max_dilatancy(rows),
    }
    with open(os.path.join(out, "element_test.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return path, summary


def _max_dilatancy(rows):
    """Peak plane-strain dilatancy angle, sin(psi) = d(area strain) / d(gamma), gamma = e_ax + e_lat
    with e_ax the axial shortening and e_lat the lateral stretch (both positive)."""
    best = 0.0
    for a, b in zip(rows, rows[5:]):
        dev = b[3] - a[3]
        de_ax = b[0] - a[0]
        de_lat = dev + de_ax  # small strain: area strain = lateral stretch - axial shortening
        dg = de_ax + de_lat
        if dg > 0:
            best = max(best, math.degrees(math.asin(max(-1.0, min(1.0, (de_lat - de_ax) / dg)))))
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(prog="element_test", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--packing", required=True)
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--target", type=float, default=0.1, help="final axial strain (default 0.1)")
    ap.add_argument("--confining", type=float, default=1e5, help="lateral stress, Pa, positive (default 1e5)")
    ap.add_argument("--dem-steps-per-strain", type=float, default=1e5)
    a = ap.parse_args(argv)
    try:
        path, s = run(a.packing, a.out, a.target, a.confining, a.dem_steps_per_strain)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from multiscale.plots import plot_element_test
    png = plot_element_test(path, os.path.join(a.out, "element_test.png"))
    print(f"element test: peak axial stress {-s['peak_axial_stress']:.4g} Pa at axial strain {s['peak_axial_strain']:.4f}, "
          f"{-s['axial_stress_at_end']:.4g} Pa at {s['axial_strain_at_end']:.4f}; peak friction angle "
          f"{s['peak_friction_angle_deg']:.1f} deg, max dilatancy {s['max_dilatancy_angle_deg']:.1f} deg; "
          f"{s['seconds']:.1f} s. Wrote {path} and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
