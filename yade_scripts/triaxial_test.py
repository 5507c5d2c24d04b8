"""Pure-DEM drained triaxial compression of one 3D RVE (yade_scripts.dem3d): the 3D counterpart of
yade_scripts.element_test.

Axial (y) compression in increments of every/10, each applied over
ceil(dem_steps_per_strain * |increment|) DEM steps like a FEM trial; the two lateral (x, z)
increments of each are chosen with the RVE's tangent so that both lateral stresses return to
``confining`` (sigma2 = sigma3, drained), and followed by up to three purely lateral corrections
while either is more than 0.5 % off. The corrections use YADE's elastic tangent, which a
yielding packing is softer than: they leave the lateral stresses up to a few per cent above
``confining`` (the recorded rows hold the stresses reached, which the friction angles use). The
parameters are those of the biaxial element test (cases.ElementTest, the one validator).

    python -m yade_scripts.triaxial_test --packing rve/rve3d_1000.yade.bin --out runs/rve3d-triaxial
"""
import argparse
import csv
import json
import os
import sys
import time

import numpy as np

from multiscale import cases
from yade_scripts import dem3d
from yade_scripts.dem3d import O

LATERAL_TOLERANCE = 0.005  # relative; lateral corrections stop below it
AXIAL, LATERAL = 1, [0, 2]  # Mandel components: y axial, x and z lateral
CRITICAL_WINDOW = 0.02  # phi_cs: the mean mobilised friction angle over this last axial strain

COLUMNS = ["axial_strain", "axial_stress", "lateral_stress_x", "lateral_stress_z", "volumetric_strain",
           "void_ratio", "coordination", "steps"]


def _lateral_increment(confining, s, T, d_axial):
    """The x and z increments that bring both lateral stresses to -confining by the tangent T,
    with the axial increment d_axial applied at the same time."""
    rhs = -confining - s[LATERAL] - T[np.ix_(LATERAL, [AXIAL])][:, 0] * d_axial
    return np.linalg.solve(T[np.ix_(LATERAL, LATERAL)], rhs)


def _increment(confining, d_axial, k):
    """One axial increment with its lateral control; returns the DEM steps taken. The control's
    tangent is YADE's (a predictor only: the corrections take out what it misses)."""
    s, T = dem3d.stress_and_tangent_yade()
    de = np.zeros(6)
    de[AXIAL] = d_axial
    de[LATERAL] = _lateral_increment(confining, s, T, d_axial)
    steps = dem3d.apply_strain(de, k, 2)
    for _ in range(3):
        s, T = dem3d.stress_and_tangent_yade()
        if np.max(np.abs(s[LATERAL] + confining)) < LATERAL_TOLERANCE * confining:
            break
        de = np.zeros(6)
        de[LATERAL] = _lateral_increment(confining, s, T, 0.0)
        steps += dem3d.apply_strain(de, k, 2)
    return steps


def run(packing, out, target=0.1, confining=1e5, dem_steps_per_strain=1e5, every=0.001, log=print):
    cases.element_test(dict(target=target, confining=confining, dem_steps_per_strain=dem_steps_per_strain,
                            every=every))  # the one validator; CaseError (a ValueError) names the key
    O.load(packing)
    try:
        dem3d.packing_dim()
    except ValueError as exc:
        raise ValueError(f"--packing {packing} {exc}") from None
    h0, vol0, solid = O.cell.hSize[1, 1], dem3d.volume(), dem3d.solid_area()
    os.makedirs(out, exist_ok=True)
    rows, steps, t0 = [], 0, time.time()

    def record():
        s = dem3d.stress()
        rows.append([1 - O.cell.hSize[1, 1] / h0, s[AXIAL], s[0], s[2], dem3d.volume() / vol0 - 1,
                     dem3d.void_ratio(solid), dem3d.coordination()[0], steps])

    record()
    while rows[-1][0] < target - 1e-12:
        for _ in range(10):
            steps += _increment(confining, -every / 10, dem_steps_per_strain)
        record()
        if len(rows) % 20 == 0:
            r = rows[-1]
            log(f"  axial strain {r[0]:.4f}: axial {r[1]:.4g} Pa, lateral {r[2]:.4g} {r[3]:.4g} Pa, "
                f"e={r[5]:.4f} ({time.time() - t0:.0f} s)")
    path = os.path.join(out, "triaxial_test.csv")
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    summary = dict(summarize(np.array(rows), every),
                   packing=os.path.relpath(os.path.abspath(packing)),  # relative to the project root
                   confining=confining, dem_steps_per_strain=dem_steps_per_strain, dem_steps=steps,
                   seconds=time.time() - t0, yade_version=dem3d.YADE_VERSION)
    with open(os.path.join(out, "triaxial_test.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return path, summary


def mobilised_friction_deg(rows):
    """The mobilised friction angle of each row: sin phi = (s1 - s3) / (s1 + s3), s1 the axial
    and s3 the mean lateral stress (compression positive)."""
    s1, s3 = -rows[:, 1], -0.5 * (rows[:, 2] + rows[:, 3])
    return np.degrees(np.arcsin((s1 - s3) / (s1 + s3)))


def dilatancy_deg(rows, span=5):
    """The triaxial dilatancy angle over windows of ``span`` rows: sin psi = -d(ev) / (2 d(e1) - d(ev))
    with e1 the axial shortening and ev the volume change, both compression positive; (m - span,)."""
    de1 = rows[span:, 0] - rows[:-span, 0]
    dev = -(rows[span:, 4] - rows[:-span, 4])
    return np.degrees(np.arcsin(np.clip(-dev / (2 * de1 - dev), -1.0, 1.0)))


def summarize(rows, every):
    """The headline numbers of a triaxial curve (rows as COLUMNS): the peak and critical-state
    friction angles, the axial strain at the peak, the largest dilatancy angle and the dilatancy
    over the last CRITICAL_WINDOW (near 0 at the critical state)."""
    phi = mobilised_friction_deg(rows)
    peak = int(np.argmax(phi))
    last = rows[:, 0] >= rows[-1, 0] - CRITICAL_WINDOW - 1e-12
    psi = dilatancy_deg(rows)
    span = min(int(round(CRITICAL_WINDOW / every)), len(rows) - 1)  # a test shorter than the window: all of it
    return {"phi_peak_deg": float(phi[peak]), "axial_strain_at_peak": float(rows[peak, 0]),
            "peak_axial_stress": float(rows[peak, 1]), "phi_cs_deg": float(np.mean(phi[last])),
            "psi_max_deg": float(np.max(psi)), "psi_end_deg": float(dilatancy_deg(rows, span)[-1]),
            "axial_strain_at_end": float(rows[-1, 0]), "volumetric_strain_at_end": float(rows[-1, 4]),
            "void_ratio_initial": float(rows[0, 5]), "void_ratio_at_end": float(rows[-1, 5]),
            "coordination_initial": float(rows[0, 6]), "lateral_stress_mean": float(np.mean(rows[:, 2:4]))}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="triaxial_test", description=__doc__,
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
    print(f"triaxial test: phi_peak {s['phi_peak_deg']:.1f} deg at axial strain {s['axial_strain_at_peak']:.4f}, "
          f"phi_cs {s['phi_cs_deg']:.1f} deg, max dilatancy {s['psi_max_deg']:.1f} deg; {s['seconds']:.1f} s. "
          f"Wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
