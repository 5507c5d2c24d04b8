"""Post-processing of run folders: Gauss-point data, shear-band detection, curve comparison.

Pure numpy on what a run wrote (gauss.h5, the problem's record file); the problem of the run's
case.toml says which file and columns hold its curve. Nothing here imports dolfinx or YADE.
"""
import math
import os

import h5py
import numpy as np

from multiscale import cases, problems
from multiscale.plots import read_csv


def run_problem(run_dir):
    """The Problem of a run folder's case.toml: its record file, columns, sizes and figure hooks."""
    return problems.build(cases.load(os.path.join(run_dir, "case.toml")).problem)


def read_record(run_dir, problem=None):
    """A run's record file (the problem's, of the run's case.toml unless given) as a dict of
    float arrays, one per column."""
    return read_csv(os.path.join(run_dir, (problem or run_problem(run_dir)).record_file))


def load_curve(run_dir, problem=None):
    """(load parameter, response compression-positive) of a run's converged steps, as its
    problem draws them (biaxial: axial strain and platen stress)."""
    problem = problem or run_problem(run_dir)
    return tuple(np.asarray(a) for a in problem.curve(read_record(run_dir, problem)))


def load_gauss(run_dir, step=None):
    """Gauss-point arrays of one saved step (the last by default), plus its attributes: 'step',
    'load', 'load_name' and the load parameter by its name (e.g. 'axial_strain')."""
    with h5py.File(os.path.join(run_dir, "gauss.h5"), "r") as f:
        names = sorted(k for k in f if k.startswith("step_"))
        if not names:
            raise ValueError(f"{run_dir}/gauss.h5 holds no step")
        name = names[-1] if step is None else f"step_{int(step):06d}"
        if name not in f:
            raise ValueError(f"{run_dir}/gauss.h5 has no {name} (has {names[0]}..{names[-1]})")
        g = f[name]
        out = {k: g[k][()] for k in g}
        out.update({k: g.attrs[k] for k in g.attrs})
    return out


def gauss_history(run_dir, index, keys=("void_ratio", "coordination", "fabric", "shear_strain")):
    """Evolution of chosen fields at one Gauss point over every saved step; 'load' holds the
    load parameter of each step."""
    hist = {"load": []}
    with h5py.File(os.path.join(run_dir, "gauss.h5"), "r") as f:
        for name in sorted(k for k in f if k.startswith("step_")):
            g = f[name]
            hist["load"].append(g.attrs["load"])
            for k in keys:
                if k in g:
                    hist.setdefault(k, []).append(g[k][index])
    return {k: np.array(v) for k, v in hist.items()}


def cell_quads(coords, n_qp=4):
    """One quadrilateral per Gauss point, tiling each cell: corners extrapolated from the 2x2
    Gauss points (at +-1/sqrt3 in the reference cell, so exact for parallelograms)."""
    pts = coords.reshape(-1, n_qp, 2)
    quads = np.empty((pts.shape[0] * n_qp, 4, 2))
    for c, p in enumerate(pts):
        centre = p.mean(axis=0)
        order = np.argsort(np.arctan2(p[:, 1] - centre[1], p[:, 0] - centre[0]))
        corners = centre + math.sqrt(3.0) * (p[order] - centre)
        for k in range(n_qp):
            prev, nxt = corners[k - 1], corners[(k + 1) % n_qp]
            quads[c * n_qp + order[k]] = [centre, 0.5 * (prev + corners[k]), corners[k], 0.5 * (corners[k] + nxt)]
    return quads


THRESHOLD = 0.5  # band points: above median + THRESHOLD x (95th percentile - median)


def shear_bands(coords, values, element_size, max_bands=3, relative_peak=0.2):
    """Straight shear bands in a Gauss-point field (accumulated deviatoric strain), by a Hough
    transform weighted by the excess over a threshold (midway between the median and the 95th percentile).

    Bands are found one at a time; each found band's points are removed before the next
    search, and a further band counts if its accumulator is at least ``relative_peak`` of
    the first's (two crossed bands share their hottest points, so the second keeps about a
    quarter of the first's weight; a single band's next candidate keeps about a tenth).

    Returns a list of dicts: angle_deg (inclination from the horizontal, 0..180),
    offset (m, of the line's normal), width_m, width_elements, strength (accumulator share)."""
    v = np.asarray(values, dtype=float)
    x = np.asarray(coords, dtype=float)
    thr = np.median(v) + THRESHOLD * (np.percentile(v, 95) - np.median(v))  # robust to hot crossings
    w = np.clip(v - thr, 0.0, None)
    if not np.any(w > 0):
        return []
    thetas = np.radians(np.arange(0.0, 180.0, 1.0))
    normals = np.stack([-np.sin(thetas), np.cos(thetas)], axis=1)  # (t, 2)
    offsets = x @ normals.T  # (n, t)
    h = 0.5 * element_size
    lo = offsets.min()
    nb = int(math.ceil((offsets.max() - lo) / h)) + 2
    bins = ((offsets - lo) / h).astype(int)
    rows = np.repeat(np.arange(len(thetas))[None, :], len(x), axis=0)
    found, first, left = [], None, w.copy()
    for _ in range(max_bands):
        acc = np.zeros((len(thetas), nb))
        np.add.at(acc, (rows, bins), left[:, None])
        acc[:, 1:] += acc[:, :-1].copy()  # a band straddling two bins counts once
        t, b = np.unravel_index(np.argmax(acc), acc.shape)
        peak = acc[t, b]
        if peak <= 0 or (first is not None and peak < relative_peak * first):
            break
        first = first or peak
        c0 = lo + b * h
        found.append((t, c0, peak / first))
        left[np.abs(offsets[:, t] - c0) < 1.5 * element_size] = 0.0  # its points are explained
    bands = []
    dists = np.array([offsets[:, t] - c0 for t, c0, _ in found]).reshape(len(found), -1)
    mine = np.argmin(np.abs(dists), axis=0) if found else None
    for k, (t, c0, strength) in enumerate(found):
        d = dists[k]
        near = (mine == k) & (np.abs(d) < 3 * element_size) & (w > 0)
        width = math.sqrt(12.0 * np.sum(w[near] * d[near] ** 2) / np.sum(w[near])) if near.any() else 0.0
        bands.append({"angle_deg": float(np.degrees(thetas[t])), "offset": float(c0), "width_m": width,
                      "width_elements": width / element_size, "strength": float(strength)})
    return bands


def inclination_from_horizontal(angle_deg):
    """A band direction (0..180 deg) as its acute inclination to the horizontal (minor stress) axis."""
    a = angle_deg % 180.0
    return a if a <= 90 else 180.0 - a


def band_predictions(phi_deg, psi_deg):
    """Classical shear-band inclinations (from the minor principal stress direction)."""
    return {"mohr_coulomb": 45 + phi_deg / 2, "roscoe": 45 + psi_deg / 2, "arthur": 45 + (phi_deg + psi_deg) / 4}


def curve_errors(ref, other):
    """Relative L2 error of other's stress-strain curve against ref's over ref's strain range
    (other interpolated), and the relative peak-stress error."""
    (ex, sx), (eo, so) = ref, other
    upto = min(ex.max(), eo.max())
    grid = ex[ex <= upto + 1e-12]
    a, b = np.interp(grid, ex, sx), np.interp(grid, eo, so)
    l2 = float(np.sqrt(np.mean((b - a) ** 2)) / np.sqrt(np.mean(a ** 2)))
    return {"l2": l2, "peak": float(so.max() / sx.max() - 1.0), "strain_range": float(upto)}


# ---------------------------------------------------------------- the strip footing

def bearing_factor_nq(phi_deg):
    """Prandtl's N_q = exp(pi tan phi) tan^2(45 deg + phi/2): q_ult = q N_q for a weightless,
    cohesionless soil under the surcharge q."""
    t = math.radians(phi_deg)
    return math.exp(math.pi * math.tan(t)) * math.tan(math.pi / 4 + t / 2) ** 2


def friction_angle(sigma1, sigma3):
    """Mobilised plane-strain friction angle (deg) of principal stresses (either sign convention)."""
    s1, s3 = abs(sigma1), abs(sigma3)
    return math.degrees(math.asin((s1 - s3) / (s1 + s3)))


def prandtl_mechanism(half_width, phi_deg, n=40):
    """Prandtl's mechanism under a rough strip footing of half-width b on the half x >= 0 (footing
    on y = 0): the active wedge, the log-spiral fan centred at the footing edge, the passive wedge.
    Returns {"outline": (m, 2) from the wedge apex on x = 0 to where the mechanism meets the
    surface, "rays": [(2, 2) segments from the edge: to the apex and to the spiral's end]}."""
    b, phi = half_width, math.radians(phi_deg)
    alpha = math.pi / 4 + phi / 2
    edge = np.array([b, 0.0])
    apex = np.array([0.0, -b * math.tan(alpha)])
    r0 = float(np.hypot(*(apex - edge)))
    theta0 = alpha - math.pi  # the direction from the edge to the apex
    theta = np.linspace(theta0, theta0 + math.pi / 2, n)
    r = r0 * np.exp((theta - theta0) * math.tan(phi))
    spiral = edge + np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)
    end = spiral[-1]
    surface = np.array([end[0] + abs(end[1]) / math.tan(math.pi / 4 - phi / 2), 0.0])
    return {"outline": np.vstack([apex, spiral, surface]), "rays": [np.array([edge, apex]), np.array([edge, end])]}


def failure_zone(stress_history, ratio):
    """Gauss points whose stress ratio q/|p| reached ``ratio`` at any saved step: stress_history
    is (steps, n, 3)."""
    from multiscale.tensors import stress_ratio
    return np.max(stress_ratio(np.asarray(stress_history)), axis=0) >= ratio


def gauss_series(run_dir, key):
    """One Gauss-point field over every saved step, (steps, n, ...)."""
    with h5py.File(os.path.join(run_dir, "gauss.h5"), "r") as f:
        return np.array([f[k][key][()] for k in sorted(f) if k.startswith("step_")])


def active_share(run_dir):
    """The share of Gauss points that ran their own DEM in each saved step (material.similarity;
    1 where the run has no "active" field: every point ran its own)."""
    with h5py.File(os.path.join(run_dir, "gauss.h5"), "r") as f:
        steps = [f[k] for k in sorted(f) if k.startswith("step_")]
        return np.array([g["active"][()].mean() if "active" in g else 1.0 for g in steps])
