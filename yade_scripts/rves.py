"""A set of RVEs hosted by one worker: one YADE scene each, stepped by the DEM kernel
(yade_scripts.dem) and answered as numpy arrays.

Nothing here talks to the driver or forks by itself: the worker's message loop
(yade_scripts.serve) checks a request and calls these methods, and the forked trial
(yade_scripts.trial) runs ``trial`` in a copy of this process. The perturbation tangent needs
its probes run on copies of the trial state: ``run_in_copy`` (trial.forked in the worker) runs
a function in one and hands its reply back. So the set is usable in-process too:

    rves = RveSet()
    load = rves.load([path, path], Stepping(k=1e5))
    head, out, stepped = rves.trial(np.tile([0.0, -1e-3, 0.0], (2, 1)))

Arrays are Mandel vectors of size mandel_size(dim) ((m, n) stresses, (m, n, n) tangents),
compression negative; dim comes from the packings loaded, and with it the DEM kernel that steps
them (yade_scripts.dem for disks, yade_scripts.dem3d for spheres: ``kernel_of_scene``).
"""
# yade_scripts.dem comes first: it pins the thread counts before numpy loads
from yade_scripts import dem  # isort: skip
from yade_scripts.dem import O  # isort: skip
from yade_scripts import dem3d  # isort: skip

import dataclasses
import os
import tempfile
import time

import numpy as np

from multiscale.tensors import mandel_size

RELAX_CHUNK = 10  # DEM steps between two equilibrium checks while relaxing


class RequestError(Exception):
    """A request the worker understood but cannot carry out (reported, worker survives)."""


@dataclasses.dataclass(frozen=True)
class Stepping:
    """How the RVEs are stepped (the load request sets it for the worker's life).

    k: DEM steps per unit strain (the largest tensor component of a trial's increment);
    min_steps: at least this many strained steps; an RVE whose unbalanced-force ratio is above
    max_unbalanced after its increment relaxes at zero strain rate for at most max_relax extra
    steps; skip_below > 0: a continued trial leaves an RVE whose change is at most this alone;
    probe > 0: a finite-difference tangent from probes of this strain; refresh "step": a
    continued trial keeps its first trial's tangent."""
    k: float = 1e5
    min_steps: int = 2
    max_unbalanced: float = 1e300
    max_relax: int = 0
    skip_below: float = 0.0
    probe: float = 0.0
    refresh: str = "trial"


def kernel_of_scene():
    """The DEM kernel of the loaded scene: the 2D one when every body has its z translation
    blocked (disks), else the 3D one; its packing_dim says whether the scene is a packing at all."""
    if len(O.bodies) and all("z" in b.state.blockedDOFs for b in O.bodies):
        return dem
    return dem3d


class RveSet:
    """The RVEs of one worker: load, trial, state, save. The functions export, replace, adopt and
    drop below move packings between RVEs and between workers (state transfers)."""

    def __init__(self, run_in_copy=None):
        self.scenes = []          # YADE scene index of each hosted RVE
        self.solid = []           # ... and its solid area (the radii never change)
        self.dim = np.zeros(0, dtype=np.int64)  # ... and its packing's dimension
        self.size = 0             # Mandel components of a strain (all RVEs have one dimension)
        self.kernel = dem         # the DEM kernel of that dimension
        self.stepping = Stepping()
        self.run_in_copy = run_in_copy

    def __len__(self):
        return len(self.scenes)

    def load(self, paths, stepping, own=False):
        """Load one packing per RVE into a new scene each. Returns the arrays of the load reply:
        dim always; unless ``own`` (packings this run wrote: a checkpoint, whose stress and
        tangent the driver keeps and whose time step it checked when the run began) also the
        stress, the tangent (eq. 1), the time step and its stable limit of each."""
        if not paths:
            raise RequestError("load: no packing files given (one per RVE)")
        if self.scenes:  # a new deal or a checkpoint's packings go to new workers
            raise RequestError(f"load: this worker already holds {len(self.scenes)} RVEs (a worker loads once)")
        scenes = [O.addScene() for _ in paths]
        stress, tangent, dt, dt_limit, solid, dim, kernels = [], [], [], [], [], [], []
        for idx, p in zip(scenes, paths):
            O.switchToScene(idx)
            try:
                O.load(p)
            except Exception as exc:  # YADE's own words are C++ internals (basic_string::...)
                raise RequestError(f"load: {p} is not a YADE packing ({type(exc).__name__}: {exc})") from None
            kern = kernel_of_scene()
            try:
                dim.append(kern.packing_dim())
                # the scene steps with the engines saved in it (nothing here sets O.engines): a
                # rolling packing keeps its moment law; refuse one whose law and disks disagree
                kern.contact_model()
            except ValueError as exc:
                raise RequestError(f"load: {p} {exc}") from None
            kernels.append(kern)
            solid.append(kern.solid_area())
            if own:
                continue
            dt.append(O.dt)
            dt_limit.append(kern.stable_timestep())
            # Right after a frictionless consolidation no contact carries shear force,
            # and YADE's getStressAndTangent then leaves out every k_t term; eq. (1)
            # itself has them, so the committed tangent at load comes from eq. (1).
            c = kern.contact_arrays()
            stress.append(kern.stress())
            tangent.append(kern.tangent_eq1(c, kern.volume()))
        if len(set(dim)) > 1:
            raise RequestError(f"load: the packings mix dimensions {sorted(set(dim))} (one worker, one dimension)")
        self.scenes, self.solid, self.stepping = scenes, solid, stepping
        self.dim, self.size, self.kernel = np.array(dim, dtype=np.int64), mandel_size(dim[0]), kernels[0]
        if own:
            return {"dim": self.dim}
        return {"dim": self.dim, "stress": np.array(stress), "tangent": np.array(tangent),
                "dt": np.array(dt), "dt_limit": np.array(dt_limit)}

    def _empty_answer(self):
        m, n = len(self.scenes), self.size
        return {"stress": np.empty((m, n)), "tangent": np.empty((m, n, n)), "dem_steps": np.empty(m, dtype=np.int64),
                "unbalanced": np.empty(m), "contacts": np.empty(m, dtype=np.int64)}

    def _step(self, j, de, rate):
        """Strain RVE j by de at ``rate`` DEM steps per unit strain (None: the load's k), then
        relax while it is out of equilibrium. Returns (DEM steps, unbalanced-force ratio)."""
        s = self.stepping
        O.switchToScene(self.scenes[j])
        kern = self.kernel
        n = kern.apply_strain(de, s.k if rate is None else float(rate), s.min_steps)
        # a rearrangement inside the RVE (a force chain buckling) can leave it out of
        # equilibrium: relax at zero strain rate, in chunks, only while it stays so
        extra, unb = 0, kern.unbalanced_force()
        while extra < s.max_relax and unb > s.max_unbalanced:
            kern.run_steps(RELAX_CHUNK)
            extra += RELAX_CHUNK
            unb = kern.unbalanced_force()
        return n + extra, unb

    def trial(self, de, previous=None, direction=None, active=None, tangent=None, rate=None):
        """Apply de[j] to every RVE j; with ``previous`` (the last trial's output), an RVE
        whose de[j] is within skip_below of zero is not stepped and keeps its previous answer.
        An RVE outside ``active`` (default all) is not stepped and answers NaN: the driver
        answers for it with a cheap model (material.surrogate_ratio).
        ``direction`` (the trial's whole increment, default de) signs the tangent probes.
        ``tangent`` (m, n, n): answer with it instead of a new one (tangent_refresh "step").
        ``rate`` (m,): each RVE's DEM steps per unit strain (default the load request's k).
        Returns (head, out, stepped) with stepped the mask of RVEs that were run."""
        direction = de if direction is None else direction
        m = len(self.scenes)
        out = self._empty_answer()
        stepped = np.ones(m, dtype=bool) if active is None else active.copy()
        if previous is not None and self.stepping.skip_below > 0:
            stepped &= np.max(np.abs(de), axis=1) > self.stepping.skip_below
        t0 = time.perf_counter()
        dem_time = 0.0
        for j in range(m):
            if not stepped[j]:
                if active is not None and not active[j]:
                    out["stress"][j], out["tangent"][j], out["unbalanced"][j], out["contacts"][j] = np.nan, np.nan, 0, -1
                else:
                    for k in ("stress", "tangent", "unbalanced", "contacts"):
                        out[k][j] = previous[k][j]
                out["dem_steps"][j] = 0
                continue
            t = time.perf_counter()
            out["dem_steps"][j], out["unbalanced"][j] = self._step(j, de[j], None if rate is None else rate[j])
            dem_time += time.perf_counter() - t
            out["stress"][j], out["tangent"][j] = self.kernel.stress_and_tangent()
            out["contacts"][j] = O.interactions.countReal()
        if tangent is not None:
            out["tangent"][:] = tangent
        elif self.stepping.probe > 0 and stepped.any():
            t = time.perf_counter()
            out["tangent"][stepped], probe_steps = probe_tangent(self, np.flatnonzero(stepped), direction)
            out["dem_steps"][stepped] += probe_steps
            dem_time += time.perf_counter() - t
        head = {"dem_seconds": dem_time, "trial_seconds": time.perf_counter() - t0, "skipped": int(m - stepped.sum())}
        return head, out, stepped

    def state(self):
        """The micro state of every RVE: void ratio, coordination, contacts, fabric, mean rotation."""
        m = len(self.scenes)
        out = {"void_ratio": np.empty(m), "coordination": np.empty(m), "fabric": np.empty((m, self.size)),
               "rotation": np.empty(m), "contacts": np.empty(m, dtype=np.int64)}
        kern = self.kernel
        for j, idx in enumerate(self.scenes):
            O.switchToScene(idx)
            out["void_ratio"][j] = kern.void_ratio(self.solid[j])
            out["coordination"][j], out["contacts"][j] = kern.coordination()
            out["fabric"][j] = kern.fabric_mandel()
            out["rotation"][j] = kern.mean_rotation()
        return out

    def save(self, items):
        """Write RVE j to path for each (j, path), through a temporary file (a crash leaves the
        old file whole). A run goes on from these files, in new workers, not from the scenes: a
        scene holds state that O.save leaves out (the collider's), and a resume from the files
        must see what the run went on with; read back in place, scenes step slower after each
        reload."""
        for j, path in items:
            O.switchToScene(self.scenes[j])
            tmp = path + ".part" + os.path.splitext(path)[1]
            O.save(tmp)
            os.replace(tmp, path)
        return len(items)


def export(rves, items):
    """The committed packings of RveSet rves's RVEs ``items`` (local indices) as bytes each, for
    another RVE to take over (a state transfer: multiscale.adaptive); the scenes go on untouched."""
    blobs = []
    with tempfile.TemporaryDirectory(prefix="rve-export-") as tmp:
        path = os.path.join(tmp, "rve.yade.bin")
        for j in items:
            O.switchToScene(rves.scenes[j])
            O.save(path)
            with open(path, "rb") as f:
                blobs.append(f.read())
    return blobs


def replace(rves, items, blobs):
    """RVE j takes the packing of blob for each (j, blob) (bytes that export gave): read into
    its own scene, as a checkpoint's packing is read."""
    with tempfile.TemporaryDirectory(prefix="rve-import-") as tmp:
        path = os.path.join(tmp, "rve.yade.bin")
        for j, blob in zip(items, blobs):
            with open(path, "wb") as f:
                f.write(blob)
            O.switchToScene(rves.scenes[j])
            try:
                O.load(path)
                if kernel_of_scene() is not rves.kernel or rves.kernel.packing_dim() != rves.dim[j]:
                    raise ValueError(f"not a {rves.dim[j]}D packing")
            except Exception as exc:
                raise RequestError(f"import: RVE {j}: not a packing of this run ({type(exc).__name__}: {exc})") from None
            rves.solid[j] = rves.kernel.solid_area()
    return len(blobs)


def adopt(rves, blobs):
    """New RVEs at the end of this set, one per blob (bytes that export gave on another
    worker): a packing moving here."""
    start = len(rves.scenes)
    rves.scenes += [O.addScene() for _ in blobs]
    rves.solid += [0.0] * len(blobs)
    rves.dim = np.concatenate([rves.dim, np.full(len(blobs), rves.dim[0] if len(rves.dim) else 0)])
    replace(rves, range(start, len(rves.scenes)), blobs)
    return len(blobs)


def drop(rves, items):
    """Let RVEs ``items`` (local indices) go (they moved to another worker): their scenes are
    emptied, and the RVEs after them move up."""
    for j in sorted(set(items), reverse=True):
        O.switchToScene(rves.scenes[j])
        O.resetThisScene()
        del rves.scenes[j], rves.solid[j]
    rves.dim = np.delete(rves.dim, sorted(set(items)))
    return len(items)


def _probe(rve_set, rves, c, sign):
    """The stresses of the given RVEs after a probe along Mandel component c (None: no probe),
    signed by ``sign``: the body of one probe run, in a copy of the trial state."""
    s, size, kern = rve_set.stepping, rve_set.size, rve_set.kernel
    probed = np.empty((len(rves), size))
    for i, j in enumerate(rves):
        O.switchToScene(rve_set.scenes[j])
        d = np.zeros(size)
        if c is not None:
            d[c] = sign[i, c] * s.probe
        n = kern.apply_strain(d, s.k, s.min_steps, steps=kern.dem_steps_for(np.full(size, s.probe), s.k, s.min_steps))
        probed[i] = kern.stress()
    return {"steps": n}, {"stress": probed}


def probe_tangent(rve_set, rves, direction):
    """Finite-difference tangent of the trial state of the given RVEs of rve_set: column c is
    the stress change a probe of stepping.probe along Mandel component c causes, signed as the
    trial's increment (the loading branch of an incrementally nonlinear packing; compression
    where it is zero), less the change the same steps bring without a probe (a trial state is
    not at rest). Each run is in a copy (rve_set.run_in_copy), so the trial state is untouched.
    Returns (tangent (len(rves), n, n), DEM steps of all the probes)."""
    if rve_set.run_in_copy is None:
        raise RequestError("trial: the perturbation tangent needs a way to run probes in a copy (run_in_copy)")
    size, probe = rve_set.size, rve_set.stepping.probe
    sign = np.where(direction[rves] > 0, 1.0, -1.0)
    tangent = np.empty((len(rves), size, size))
    steps, base = 0, None
    for c in (None, *range(size)):
        msg = rve_set.run_in_copy(lambda: _probe(rve_set, rves, c, sign))
        if msg is None:
            raise RuntimeError("a tangent probe crashed")
        steps += msg[0]["steps"]
        if c is None:
            base = msg[1]["stress"]
            continue
        tangent[:, :, c] = (msg[1]["stress"] - base) / (sign[:, c:c + 1] * probe)
    return tangent, steps
