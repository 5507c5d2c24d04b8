"""The material-point interface the FEM talks to (``Material``), and a linear-elastic point.

Strains and stresses are Mandel vectors (multiscale.tensors), compression negative. A
material holds ``n_points`` Gauss points in the FEM's quadrature order and knows nothing
of meshes or boundaries; the solver calls rollback() at the start of every load-step
attempt, evaluate() per Newton iteration and commit() on acceptance. Implemented by
LinearElastic (here), the RVE pool (multiscale.pool) and the tests' doubles.
"""
import abc
import os

import numpy as np


class MaterialError(RuntimeError):
    """The material cannot give a trustworthy answer, and a smaller increment would not help
    (e.g. RVEs far from quasi-static equilibrium): the run must stop and say what to change."""


class TrialError(MaterialError):
    """This trial has no usable answer, but a smaller increment may (e.g. an RVE that a
    Newton iterate's strain tore apart): the step is cut back, not the run stopped."""


class Material(abc.ABC):
    """What the solver needs of a material: n_points Gauss points in the FEM's order, a
    committed state, and trials from it. ``stress`` (n, m) and ``tangent`` (n, m, m) are the
    committed values (m = 3 Mandel components in 2D); ``diagnostics`` holds per-point arrays
    of the last trial (``dem_steps``, ``unbalanced``, ... or nothing)."""
    n_points: int
    stress: np.ndarray
    tangent: np.ndarray
    diagnostics: dict = {}

    @abc.abstractmethod
    def evaluate(self, dstrain):
        """Trial from the committed state: strain increments (n, m) -> (stress (n, m), tangent (n, m, m))."""

    @abc.abstractmethod
    def commit(self):
        """The last trial becomes the committed state."""

    @abc.abstractmethod
    def rollback(self):
        """Drop any trial: the next evaluate starts from the committed state."""

    @abc.abstractmethod
    def save_state(self, directory):
        """Write the committed state into a checkpoint folder."""

    @abc.abstractmethod
    def load_state(self, directory):
        """Restore the committed state that save_state wrote."""

    def micro_state(self):
        """Per-point arrays of the committed state for output (void_ratio, coordination, ...)."""
        return {}

    def close(self):
        """Release processes and files."""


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


class LinearElastic(Material):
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

    def save_state(self, directory):
        np.save(os.path.join(directory, "linear_elastic_stress.npy"), self.stress)

    def load_state(self, directory):
        self.stress = np.load(os.path.join(directory, "linear_elastic_stress.npy"))
        self._trial = None
