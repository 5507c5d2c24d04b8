"""Material wrappers around an RveMaterial that run fewer DEMs than there are Gauss points:
Similarity (material.similarity), points with the same history share one DEM run; MixedFidelity
(material.surrogate_ratio), some points answered by a cheap model fitted to their own RVE.

Similarity. A point is active, with its own DEM, or inactive, tied to an active associate whose
strain, stress and last strain increment lay within the grid of multiscale.similarity when it was
tied. No point is tied before the first step: until then none has an increment, and points that
start alike but are strained apart (a footing's) would all be answered by one. An inactive point's
RVE is not stepped; it answers from its associate's trial: its own committed stress plus
the associate's stress increment plus the associate's tangent times the difference of their
strain increments, with the associate's tangent. Its drift, the strain its path has taken apart
from its associate's (the largest component of the increments' difference, summed over steps,
from their strain distance when tied), grows each step; past the tolerance it is reactivated
from a copy of its associate's committed packing (rve.copy_packings) and takes its associate's
committed stress and tangent. Ties and reactivations happen only between steps, after a commit,
never inside one: the active set is fixed for every attempt and Newton iteration of a step. A
reactivated point runs its own DEM for HOLD steps before it may be tied again (its stress is its
associate's copy at first, and would tie it back at once). With material.rebalance, the active
points are dealt across the workers after each step by their DEM steps in it, a packing moving
where that takes the slowest worker's share down (rve.move_packings). Everything is decided from committed
arrays in Gauss-point order, so the run is the same on any number of workers and resumes
bitwise (the association is in the checkpoint).

Mixed fidelity.
A point whose stress ratio q/|p| is below the threshold is answered by
sigma = sigma_rve + a D_rve (strain since its RVE last ran), with sigma_rve, D_rve the RVE's last
answer and tangent and a its secant factor (the RVE's work over all its strain against D_rve's);
it goes back to its RVE (for the rest of the step, never the other way inside a step) once that
predicted ratio reaches the threshold or its strain since the last run passes the refresh
strain. A point runs its RVE in the first step (cases.Material says the same).
"""
import os

import numpy as np

import logging

from multiscale import rve as rve_material
from multiscale import similarity
from multiscale.material import Material, check_strain_increment
from multiscale.tensors import largest_component, stress_ratio
from multiscale.workers import fewest_moves

log = logging.getLogger("multiscale")

HOLD = 5  # steps a reactivated point runs its own DEM before it may be tied again
# the Similarity arrays of a checkpoint (in the RveMaterial's file, beside its own)
SIMILARITY_KEYS = ("associate", "drift", "strain", "increment", "origin", "hold", "p0", "step_associate")
SECANT_RANGE = (0.02, 1.0)  # the cheap model's fitted stiffness factor, bounded
# the arrays of a checkpoint (in the RveMaterial's file, beside its own)
STATE_KEYS = ("rve_stress", "secant", "rve_strain", "rve_tangent", "lag", "step_surrogate")


class RveWrapper(Material):
    """What a wrapper of an RveMaterial (self.rve) passes through to it: the committed state and
    the run's figures are the RVE material's."""
    stress = property(lambda self: self.rve.stress)
    tangent = property(lambda self: self.rve.tangent)
    diagnostics = property(lambda self: self.rve.diagnostics)
    timing = property(lambda self: self.rve.timing)
    n_workers = property(lambda self: self.rve.n_workers)
    procs = property(lambda self: self.rve.procs)
    loose_note = property(lambda self: self.rve.loose_note)

    def rollback(self):
        self.rve.rollback()

    def close(self):
        self.rve.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class MixedFidelity(RveWrapper):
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


class Similarity(RveWrapper):
    """rve (an RveMaterial) whose points with the same history share one DEM run (module
    docstring); tolerance: the drift (strain) that reactivates an inactive point, and the grid
    cell's scale; origin (n,): the packing each point started from (points of different origins
    are never tied)."""

    def __init__(self, rve, tolerance, origin):
        self.rve, self.tolerance = rve, float(tolerance)
        self.n_points, self.strain_size = rve.n_points, rve.strain_size
        n = self.n_points
        self.associate = np.arange(n)  # the active point that answers for each (itself: active)
        self.drift = np.zeros(n)
        self.strain = np.zeros((n, self.strain_size))  # each point's accumulated strain
        self.increment = np.zeros((n, self.strain_size))  # and its last committed increment
        self.origin = np.asarray(origin, dtype=np.int64).copy()
        self.hold = np.ones(n, dtype=np.int64)  # none tied before the first step
        self.p0 = similarity.initial_pressure(rve.initial_stress)
        self.changes = (0, 0, 0)  # (reactivated, tied, moved) at the last commit
        self._de = None
        self._tie()
        self.step_associate = self.associate.copy()  # the association the last committed step ran with

    active = property(lambda self: self.associate == np.arange(self.n_points))

    def evaluate(self, dstrain):
        de = check_strain_increment(dstrain, self.n_points, self.strain_size)
        rve_material.check_trial_strain(de)
        active = self.active
        cat = self.rve.trial(np.where(active[:, None], de, 0.0), active=active)
        tied = np.flatnonzero(~active)
        a = self.associate[tied]
        d = cat["tangent"][a]
        cat["stress"][tied] = (self.stress[tied] + cat["stress"][a] - self.stress[a]
                               + np.einsum("nij,nj->ni", d, de[tied] - de[a]))
        cat["tangent"][tied] = d
        self._de = de
        self.rve.accept(cat)
        return cat["stress"].copy(), cat["tangent"].copy()

    def commit(self):
        self.rve.commit()
        tied = np.flatnonzero(~self.active)
        self.drift[tied] += largest_component(self._de[tied] - self._de[self.associate[tied]])
        self.strain += self._de
        self.increment = self._de.copy()
        self.hold = np.maximum(self.hold - 1, 0)
        self._de = None
        self.step_associate = self.associate.copy()
        back = self._reactivate()
        self.changes = (back, self._tie(), self._balance())
        log.info("similarity: %d of %d points active (%.1f %%), %d reactivated, %d tied, %d moved between workers",
                 self.active.sum(), self.n_points, 100.0 * self.active.mean(), *self.changes)

    def _balance(self):
        """With material.rebalance: the active points dealt across the workers by their cost in
        the step just done (a reactivated point's: its associate's), moving the fewest packings
        that take the slowest worker's share 5 % down (workers.fewest_moves). By DEM steps, not
        seconds: the moves, and so the run, are the same each time."""
        if not self.rve.rebalance:
            return 0
        cost = self.rve.step_dem_steps[self.step_associate] * self.active
        moves = fewest_moves(cost, self.rve.parts)
        rve_material.move_packings(self.rve, moves)
        return len(moves)

    def _reactivate(self):
        """Inactive points whose drift passed the tolerance take a copy of their associate's
        packing and state, and run their own DEM again."""
        back = np.flatnonzero(~self.active & (self.drift > self.tolerance))
        source = self.associate[back]
        rve_material.copy_packings(self.rve, source, back)
        self.associate[back], self.drift[back], self.hold[back] = back, 0.0, HOLD
        self.origin[back] = self.origin[source]
        return back.size

    def _tie(self):
        """Active points (not on hold) in one grid cell are tied to its lowest-index one, and the
        points tied to them follow, their drift grown by the distance."""
        active = self.active
        feats = similarity.features(self.strain, self.stress, self.p0, self.increment)
        rep = similarity.groups(feats, self.origin, similarity.COARSEN * self.tolerance, active & (self.hold == 0))
        tie = np.flatnonzero((rep >= 0) & (rep != np.arange(self.n_points)))
        if not tie.size:
            return 0
        moved = np.arange(self.n_points)
        moved[tie] = rep[tie]
        offset = np.zeros(self.n_points)
        offset[tie] = similarity.distance(self.strain, tie, rep[tie])
        self.drift += offset[self.associate]  # the tied points, and those tied to them
        self.associate = moved[self.associate]
        return tie.size

    def micro_state(self):
        """Of the last committed step: which points ran their own DEM in it ("active"), and for
        one that did not, its associate's micro state (its own RVE was not stepped)."""
        out = self.rve.micro_state()
        for k, v in out.items():
            if k != "dem_steps":
                out[k] = v[self.step_associate]
        out["active"] = (self.step_associate == np.arange(self.n_points)).astype(float)
        return out

    def save_state(self, directory):
        self.rve.save_state(directory, extra={k: getattr(self, k) for k in SIMILARITY_KEYS})

    def load_state(self, directory):
        with np.load(os.path.join(directory, rve_material.STATE_FILE)) as z:
            missing = [k for k in SIMILARITY_KEYS if k not in z.files]
            if missing:
                raise ValueError(f"checkpoint {directory} holds no {', '.join(missing)} of material.similarity "
                                 "(written without it, or by an earlier version): resume it with the settings it ran with")
            for k in SIMILARITY_KEYS:
                setattr(self, k, z[k].copy())
        self._de = None
        self.rve.load_state(directory)
