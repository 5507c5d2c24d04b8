"""The material-point interface the FEM talks to, and a linear-elastic point.

Notation (one convention across the wire and the FEM): 2D Mandel vectors
    strain  e = [exx, eyy, sqrt(2)*exy]      (exy is the tensor component)
    stress  s = [sxx, syy, sqrt(2)*sxy]
so that s . e is the work product and a tangent D (3x3) with s = D e is a
symmetric matrix when the fourth-order tensor has major symmetry.
Compression is negative.

A material holds ``n_points`` Gauss points, in the FEM's quadrature order.
  evaluate(dstrain)  trial from the last committed state: strain increment
                     (n, 3) -> total stress (n, 3), tangent (n, 3, 3)
  commit()           the last trial becomes the committed state
  rollback()         drop any trial state (called at the start of every load-step attempt)
  stress, tangent    committed stress (n, 3) and tangent (n, 3, 3)
  micro_state()      dict of per-point arrays (void_ratio, coordination, ...)
  diagnostics        dict of per-point arrays from the last trial (may be empty)
  save_state(dir) / load_state(dir)   checkpoint and restore the committed state
  close()
"""
import math
import os

import numpy as np

SQRT2 = math.sqrt(2.0)


class MaterialError(RuntimeError):
    """The material cannot give a trustworthy answer, and a smaller increment would not help
    (e.g. RVEs far from quasi-static equilibrium): the run must stop and say what to change."""


class TrialError(MaterialError):
    """This trial has no usable answer, but a smaller increment may (e.g. an RVE that a
    Newton iterate's strain tore apart): the step is cut back, not the run stopped."""


def tensor_to_mandel(t):
    """(..., 2, 2) symmetric tensors -> (..., 3) Mandel vectors."""
    t = np.asarray(t, dtype=float)
    return np.stack([t[..., 0, 0], t[..., 1, 1], SQRT2 * 0.5 * (t[..., 0, 1] + t[..., 1, 0])], axis=-1)


def mandel_to_tensor(v):
    """(..., 3) Mandel vectors -> (..., 2, 2) symmetric tensors."""
    v = np.asarray(v, dtype=float)
    out = np.empty(v.shape[:-1] + (2, 2))
    out[..., 0, 0] = v[..., 0]
    out[..., 1, 1] = v[..., 1]
    out[..., 0, 1] = out[..., 1, 0] = v[..., 2] / SQRT2
    return out


def mean_and_deviatoric(stress):
    """2D mean stress p = tr(sigma)/2 and deviatoric stress q = sqrt(s:s/2) = (s1 - s2)/2,
    the radius of Mohr's circle (the paper's "sqrt(s:s)/2" read as sqrt(s:s/2))."""
    t = mandel_to_tensor(stress)
    p = 0.5 * (t[..., 0, 0] + t[..., 1, 1])
    dev = t - p[..., None, None] * np.eye(2)
    q = np.sqrt(0.5 * np.einsum("...ij,...ij->...", dev, dev))
    return p, q


def fabric_anisotropy(fabric):
    """(F1 - F2) / (F1 + F2) of 2D Mandel fabric tensors (= q/p of the fabric): 0 isotropic."""
    p, q = mean_and_deviatoric(fabric)
    return np.divide(q, p, out=np.zeros_like(q), where=p != 0)


def check_strain_increment(dstrain, n_points):
    """Validate a strain-increment array; return it as float64 (n, 3)."""
    a = np.asarray(dstrain, dtype=float)
    if a.shape != (n_points, 3):
        raise ValueError(f"strain increment must have shape ({n_points}, 3) (Mandel xx, yy, sqrt2*xy), got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        raise ValueError(f"strain increment has NaN/inf at Gauss points {bad[:10].tolist()}")
    return a


def isotropic_tangent(young, poisson):
    """Plane-strain isotropic elasticity in Mandel notation."""
    lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
    mu = young / (2 * (1 + poisson))
    return np.array([[lam + 2 * mu, lam, 0.0], [lam, lam + 2 * mu, 0.0], [0.0, 0.0, 2 * mu]])


class LinearElastic:
    """Isotropic plane-strain linear elasticity with an initial stress.

    For verifying the FEM algebra against analytic solutions; never a stand-in
    for the DEM in integration tests."""

    def __init__(self, n_points, young, poisson, initial_stress=(0.0, 0.0, 0.0)):
        if not young > 0:
            raise ValueError(f"young must be > 0, got {young}")
        if not -1.0 < poisson < 0.5:
            raise ValueError(f"poisson must be in (-1, 0.5), got {poisson}")
        self.n_points = int(n_points)
        self.D = isotropic_tangent(young, poisson)
        self.stress = np.tile(np.asarray(initial_stress, dtype=float), (self.n_points, 1))
        self.tangent = np.tile(self.D, (self.n_points, 1, 1))
        self._trial = None
        self.diagnostics = {}

    def evaluate(self, dstrain):
        de = check_strain_increment(dstrain, self.n_points)
        self._trial = self.stress + de @ self.D.T
        return self._trial.copy(), self.tangent.copy()

    def commit(self):
        if self._trial is None:
            raise RuntimeError("commit() before any evaluate()")
        self.stress = self._trial
        self._trial = None

    def rollback(self):
        self._trial = None

    def micro_state(self):
        return {}

    def save_state(self, directory):
        np.save(os.path.join(directory, "linear_elastic_stress.npy"), self.stress)

    def load_state(self, directory):
        self.stress = np.load(os.path.join(directory, "linear_elastic_stress.npy"))
        self._trial = None

    def close(self):
        pass
