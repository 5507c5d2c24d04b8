"""The worker's message loop: read a request from the driver, check what it holds, hand it to
the RVE set (yade_scripts.rves) or the forked trial (yade_scripts.trial), reply.

Requests (op) and what they may hold; every reply carries op ("ok" or "error"), id and pid:
  load     paths (one packing file per RVE), own, the stepping keys of STEPPING
           -> count; arrays dim (one per RVE), and unless own: stress, tangent, dt, dt_limit
  trial    continue; arrays dstrain (m, n), active (m,) bools, rate (m,)
           -> dem_seconds, trial_seconds, skipped, discard_seconds, fork_seconds;
              arrays stress, tangent, dem_steps, unbalanced, contacts
  commit   (the pending trial's child answers it) -> nothing
  state    -> arrays void_ratio, coordination, fabric, rotation, contacts
  save     items: [[local index, path], ...] -> saved
  export   items: [local index, ...] -> arrays packing (uint8, the packings' bytes end to end),
           sizes (bytes of each)
  import   items: [local index, ...]; arrays packing, sizes (as export gave them) -> imported
  adopt    arrays packing, sizes: new RVEs at the end (packings moving here) -> adopted
  drop     items: [local index, ...]: RVEs that moved away; those after move up -> dropped
  shutdown -> nothing; the worker exits
A request that cannot be carried out gets a one-line error and the worker goes on; a frame that
breaks the framing ends it (exit code 3).
"""
# yade_scripts.dem comes first (through rves): it pins the thread counts before numpy loads
from yade_scripts.rves import RequestError, RveSet, Stepping, adopt, drop, export, replace  # isort: skip

import math
import os
import sys
import traceback

import numpy as np

from multiscale import protocol
from yade_scripts import trial

MAX_STRAIN = 1.0  # the largest Mandel component a trial may carry (the driver stops at 0.5)

# what a load request may set: wire key -> (Stepping field, the case key named in errors, check)
STEPPING = {
    "dem_steps_per_strain": ("k", "dem_steps_per_strain", (float, 0, True, None)),
    "min_dem_steps": ("min_steps", "min_dem_steps", (int, 1)),
    "max_unbalanced": ("max_unbalanced", "max_unbalanced", (float, 0, True, None)),
    "max_relax_steps": ("max_relax", "max_relax_steps", (int, 0)),
    "skip_below": ("skip_below", "skip_strain_change", (float, 0, False, None)),
    "tangent_refresh": ("refresh", "tangent_refresh", ("trial", "step")),
    "probe_strain": ("probe", "probe_strain", (float, 0, True, 0.05)),  # 0: no probes
}


def _check_value(key, value, rule):
    """RequestError unless value passes rule: (float, lo, lo open, hi), (int, lo) or the choices."""
    key = "material." + key
    if rule[0] is int:
        if isinstance(value, bool) or not isinstance(value, int) or value < rule[1]:
            raise RequestError(f"{key} must be an integer >= {rule[1]}, got {value!r}")
    elif rule[0] is float:
        _, lo, lo_open, hi = rule
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RequestError(f"{key} must be a number, got {value!r}")
        if isinstance(value, int) and abs(value) > sys.float_info.max or not math.isfinite(value):
            raise RequestError(f"{key} must be finite, got {value!r}")
        value = float(value)
        if value <= lo if lo_open else value < lo:
            raise RequestError(f"{key} must be {'>' if lo_open else '>='} {lo:g}, got {value:g}")
        if hi is not None and value > hi:
            raise RequestError(f"{key} must be <= {hi:g}, got {value:g}")
    elif not isinstance(value, str) or value not in rule:
        raise RequestError(f"{key} must be one of {', '.join(map(repr, rule))}, got {value!r}")


def check_stepping(h, current):
    """The Stepping a load request sets: its keys over ``current``, each checked."""
    values = {}
    for wire, (name, key, rule) in STEPPING.items():
        value = h.get(wire, getattr(current, name))
        if wire != "probe_strain" or value != 0:  # 0: no probes (not the perturbation tangent)
            _check_value(key, value, rule)
        values[name] = value
    return Stepping(k=float(values["k"]), min_steps=values["min_steps"],
                    max_unbalanced=float(values["max_unbalanced"]), max_relax=values["max_relax"],
                    skip_below=float(values["skip_below"]), probe=float(values["probe"]),
                    refresh=values["refresh"])


def check_paths(h):
    paths = h.get("paths")
    if not isinstance(paths, list) or not paths or not all(isinstance(p, str) for p in paths):
        raise RequestError("load: 'paths' must be a non-empty list of packing files, one per RVE")
    for p in paths:
        if not os.path.isfile(p):
            raise RequestError(f"load: packing file {p!r} does not exist")
    return paths


def check_trial(arrays, m, n, k):
    """(dstrain, active, rate) of a trial request to m RVEs of n strain components, k the load's
    DEM steps per unit strain; active and rate may be None."""
    de = arrays.get("dstrain")
    if de is None or de.shape != (m, n) or de.dtype.kind != "f":
        shape = None if de is None else de.shape
        raise RequestError(f"trial: 'dstrain' must be a float array of shape ({m}, {n}), got {shape}")
    if not np.all(np.isfinite(de)):
        raise RequestError("trial: 'dstrain' contains NaN or inf")
    if np.abs(de).max(initial=0.0) > MAX_STRAIN:  # k x strain DEM steps: it would never end
        raise RequestError(f"trial: 'dstrain' holds a component above {MAX_STRAIN} (one trial)")
    active = arrays.get("active")  # bools travel as uint8
    if active is not None:
        if active.shape != (m,) or active.dtype != np.uint8 or active.max(initial=0) > 1:
            raise RequestError(f"trial: 'active' must be a bool array of shape ({m},)")
        active = active.astype(bool)
    rate = arrays.get("rate")
    top = protocol.RATE_FACTOR * k
    if rate is not None and (rate.shape != (m,) or rate.dtype.kind != "f" or not np.all((rate > 0) & (rate <= top))):
        raise RequestError(f"trial: 'rate' must be a float array of shape ({m},) of DEM steps "
                           f"per unit strain in (0, {top:g}] ({protocol.RATE_FACTOR:g} x the load request's k)")
    return de, active, rate


def check_items(h, m):
    items = h.get("items")
    if not isinstance(items, list):
        raise RequestError("save: 'items' must be a list of [local index, path]")
    for it in items:
        if not (isinstance(it, list) and len(it) == 2 and isinstance(it[0], int)
                and 0 <= it[0] < m and isinstance(it[1], str)):
            raise RequestError(f"save: bad item {it!r} (this worker holds {m} RVEs)")
    return items


def check_locals(h, m, op):
    items = h.get("items")
    if not (isinstance(items, list) and all(isinstance(j, int) and not isinstance(j, bool) and 0 <= j < m
                                            for j in items)):
        raise RequestError(f"{op}: 'items' must be a list of local RVE indices in 0..{m - 1}")
    return items


def split_packings(items, arrays):
    """The packings' bytes of an import request, one per item."""
    blob, sizes = arrays.get("packing"), arrays.get("sizes")
    if (blob is None or sizes is None or blob.dtype != np.uint8 or blob.ndim != 1 or sizes.shape != (len(items),)
            or sizes.dtype.kind != "i" or np.any(sizes < 1) or int(sizes.sum()) != blob.size):
        raise RequestError("arrays 'packing' (uint8) and 'sizes' (one positive count per RVE, "
                           "summing to the packing's length) are required")
    ends = np.cumsum(sizes)
    return [blob[e - s:e].tobytes() for s, e in zip(sizes.tolist(), ends.tolist())]


class Server:
    """Serves one driver connection with the RVEs of this worker."""

    def __init__(self, chan, worker_id):
        self.chan = chan
        self.id = worker_id
        self.rves = RveSet(run_in_copy=trial.forked)
        self.trial = trial.Trial(self.rves, chan)

    def load(self, h, arrays):
        paths = check_paths(h)
        stepping = check_stepping(h, self.rves.stepping)
        return {"count": len(paths)}, self.rves.load(paths, stepping, own=bool(h.get("own")))

    def run_trial(self, h, arrays):
        de, active, rate = check_trial(arrays, len(self.rves), self.rves.size, self.rves.stepping.k)
        return self.trial.run(de, active, rate, proceed=bool(h.get("continue")))

    def state(self, h, arrays):
        return {}, self.rves.state()

    def save(self, h, arrays):
        # this process holds the committed scenes (a pending trial lives in its child, which goes on)
        return {"saved": self.rves.save(check_items(h, len(self.rves)))}, {}

    def export(self, h, arrays):
        blobs = export(self.rves, check_locals(h, len(self.rves), "export"))
        return {}, {"packing": np.frombuffer(b"".join(blobs), dtype=np.uint8),
                    "sizes": np.array([len(b) for b in blobs], dtype=np.int64)}

    def import_(self, h, arrays):
        self._between_steps("import")
        items = check_locals(h, len(self.rves), "import")
        if not items:
            return {"imported": 0}, {}
        return {"imported": replace(self.rves, items, split_packings(items, arrays))}, {}

    def adopt(self, h, arrays):
        self._between_steps("adopt")
        sizes = arrays.get("sizes")
        n = 0 if sizes is None else len(sizes)
        if not n:
            return {"adopted": 0}, {}
        return {"adopted": adopt(self.rves, split_packings([None] * n, arrays))}, {}

    def drop(self, h, arrays):
        self._between_steps("drop")
        items = check_locals(h, len(self.rves), "drop")
        if len(set(items)) == len(self.rves):
            raise RequestError("drop: a worker keeps at least one RVE")
        return {"dropped": drop(self.rves, items)}, {}

    def _between_steps(self, op):
        # a pending trial's child holds scenes forked from the RVEs as they were
        if self.trial.child is not None:
            raise RequestError(f"{op}: a trial is pending (commit or discard it first)")

    def _answer(self, op, h, arrays):
        """The reply (head, arrays) to a request other than shutdown; a commit never returns here."""
        handlers = {"load": self.load, "trial": self.run_trial, "state": self.state, "save": self.save,
                    "export": self.export, "import": self.import_, "adopt": self.adopt, "drop": self.drop}
        if op == "commit":
            self.trial.commit(h.get("id"))
        if op not in handlers:
            raise RequestError(f"unknown operation {op!r}")
        if op != "load" and not len(self.rves):
            raise RequestError(f"{op}: no RVEs loaded")
        return handlers[op](h, arrays)

    def _fatal(self, exc):
        """Framing can no longer be trusted: say why and leave (exit code 3)."""
        try:
            self.chan.send({"op": "error", "error": str(exc), "fatal": True, "pid": os.getpid()})
        except OSError:
            pass
        print(f"worker {self.id}: {exc}", file=sys.stderr)
        return 3

    def serve(self):
        """Answer requests until the driver closes or says shutdown (0) or the framing breaks (3)."""
        while True:
            try:
                h, arrays = self.chan.recv()
            except protocol.PeerClosed:
                return 0
            except protocol.ProtocolError as exc:
                return self._fatal(exc)
            op, rid = h.get("op"), h.get("id")
            reply = {"op": "ok", "id": rid, "pid": os.getpid()}
            try:
                if op == "shutdown":
                    self.trial.discard()
                    self.chan.send(reply)
                    return 0
                head, out = self._answer(op, h, arrays)
                reply.update(head)
                self.chan.send(reply, out)
            except trial.Promoted as p:
                self.trial.child = None
                self.chan.send({"op": "ok", "id": p.reply_id, "pid": os.getpid()})
            except RequestError as exc:
                self.chan.send({"op": "error", "id": rid, "error": str(exc), "pid": os.getpid()})
            except Exception as exc:
                traceback.print_exc()
                self.chan.send({"op": "error", "id": rid, "error": f"{type(exc).__name__}: {exc}", "pid": os.getpid()})
