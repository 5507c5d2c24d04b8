"""Mixed fidelity (material.surrogate_ratio): a Material wrapper around an RveMaterial that
answers some Gauss points with a cheap model fitted to their own RVE instead of a DEM run.

A point whose stress ratio q/|p| is below the threshold is answered by
sigma = sigma_rve + a D_rve (strain since its RVE last ran), with sigma_rve, D_rve the RVE's last
answer and tangent and a its secant factor (the RVE's work over all its strain against D_rve's);
it goes back to its RVE (for the rest of the step, never the other way inside a step) once that
predicted ratio reaches the threshold or its strain since the last run passes the refresh
strain. A point runs its RVE in the first step (cases.Material says the same).
"""
import os

import numpy as np

from multiscale import rve as rve_material
from multiscale.material import Material, check_strain_increment
from multiscale.tensors import largest_component, stress_ratio

SECANT_RANGE = (0.02, 1.0)  # the cheap model's fitted stiffness factor, bounded
# the arrays of a checkpoint (in the RveMaterial's file, beside its own)
STATE_KEYS = ("rve_stress", "secant", "rve_strain", "rve_tangent", "lag", "step_surrogate")


class MixedFidelity(Material):
    """rve (an RveMaterial) with the points below ratio answered by the cheap model; refresh:
    the strain since a point's RVE last ran (largest Mandel component) that sends it back."""

    def __init__(self, rve, ratio, refresh=1e-3):
        self.rve = rve
        self.surrogate_ratio, self.surrogate_refresh = float(ratio), float(refresh)
        self.n_points, self.strain_size = rve.n_points, rve.strain_size
        # each RVE's answer when it last ran, and the strain the cheap model took for it since
        # (committed values)
        self.rve_stress, self.rve_tangent = rve.stress.copy(), rve.tangent.copy()
        self.secant = np.full(self.n_points, np.nan)  # fitted at each run; NaN: not run yet
        self.rve_strain = np.zeros((self.n_points, self.strain_size))  # all the strain each RVE has been given
        self.lag = np.zeros((self.n_points, self.strain_size))
        self._dem = None  # the points run by their RVE in this step (it only grows inside a step)
        self.step_surrogate = np.zeros(self.n_points, dtype=bool)

    # the committed state and the run's figures are the RVE material's
    stress = property(lambda self: self.rve.stress)
    tangent = property(lambda self: self.rve.tangent)
    diagnostics = property(lambda self: self.rve.diagnostics)
    timing = property(lambda self: self.rve.timing)
    n_workers = property(lambda self: self.rve.n_workers)
    procs = property(lambda self: self.rve.procs)
    loose_note = property(lambda self: self.rve.loose_note)

    def evaluate(self, dstrain):
        de = check_strain_increment(dstrain, self.n_points, self.strain_size)
        rve_material.check_trial_strain(de)
        send, guess = self._select(de)
        cat = self.rve.trial(send, active=self._dem)
        cheap = ~self._dem
        cat["stress"][cheap] = guess[cheap]
        cat["tangent"][cheap] = self.secant[cheap, None, None] * self.rve_tangent[cheap]
        self.rve.accept(cat)
        return cat["stress"].copy(), cat["tangent"].copy()

    def _select(self, de):
        """Which points run their RVE in this trial, the strain they are sent (everything since
        the RVE last ran), and the cheap model's stress for all."""
        total = self.lag + de
        scale = np.nan_to_num(self.secant, nan=1.0)[:, None]
        guess = self.rve_stress + scale * np.einsum("nij,nj->ni", self.rve_tangent, total)
        if self._dem is None:  # the step's first trial: by the committed state; a point whose
            # RVE has not run yet has no fitted model
            self._dem = (stress_ratio(self.stress) >= self.surrogate_ratio) | np.isnan(self.secant)
        self._dem |= (stress_ratio(guess) >= self.surrogate_ratio) | (largest_component(total) > self.surrogate_refresh)
        self._total = total
        return np.where(self._dem[:, None], total, 0.0), guess

    def rollback(self):
        self.rve.rollback()

    def commit(self):
        self.rve.commit()
        ran = self._dem
        # the cheap model of a point is its RVE's last tangent scaled by a secant factor fitted
        # to everything that RVE has done since the start: the Kruyt-Rothenburg tangent holds
        # every contact stiff, and a packing that slides answers softer (over all of its strain,
        # not the last step's, so that the DEM's noise on small increments does not set it)
        self.rve_strain[ran] += self._total[ran]
        de, ds = self.rve_strain[ran], self.stress[ran] - self.rve.initial_stress[ran]
        stiff = np.einsum("ni,nij,nj->n", de, self.tangent[ran], de)
        work = np.einsum("ni,ni->n", ds, de)
        fit = np.divide(work, stiff, out=np.ones_like(work), where=stiff > 0)
        self.secant[ran] = np.clip(fit, SECANT_RANGE[0], SECANT_RANGE[1])
        self.rve_stress[ran], self.rve_tangent[ran] = self.stress[ran], self.tangent[ran]
        self.lag = np.where(ran[:, None], 0.0, self._total)
        self.step_surrogate, self._dem = ~ran, None

    def micro_state(self):
        out = self.rve.micro_state()
        out["surrogate"] = self.step_surrogate.astype(float)  # 1: answered by the cheap model
        return out

    def save_state(self, directory):
        self.rve.save_state(directory, extra={k: getattr(self, k) for k in STATE_KEYS})

    def load_state(self, directory):
        with np.load(os.path.join(directory, rve_material.STATE_FILE)) as z:
            for k in STATE_KEYS:
                setattr(self, k, z[k])
        self._dem = None
        self.rve.load_state(directory)

    def close(self):
        self.rve.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
