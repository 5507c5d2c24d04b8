"""The long-lived RVE worker: hosts many RVEs (one YADE scene each) and serves
trial / commit / state / save requests from the driver over an authenticated socket.

    MULTISCALE_SECRET=... python -m yade_scripts.rve_worker --connect HOST:PORT --worker ID

Exact rollback by fork: the process that talks to the driver always holds the
committed state. A trial runs in a forked child (copy-on-write, so it costs
page copies, not serialization) that reports its results through a pipe and
then waits. Another trial kills that child and forks a fresh one from the
committed state; a commit hands the connection to the child, which becomes
the server, and the old process exits. Scenes are never serialized on the hot
path. A trial may instead ask the pending child to continue: it then applies
only the change of the strain increment on top of its own trial state. The worker's pid therefore changes at each commit; the driver tracks the
process group and the ``pid`` field of every reply.
"""
# yade_scripts.dem comes first: it pins the thread counts before numpy loads
from yade_scripts import dem  # isort: skip
from yade_scripts.dem import O  # isort: skip

import argparse
import os
import signal
import struct
import sys
import time
import traceback

import numpy as np

from multiscale import cases, protocol


RELAX_CHUNK = 10  # DEM steps between two equilibrium checks while relaxing
MAX_STRAIN = 1.0  # the largest Mandel component a trial may carry (the driver stops at 0.5)


class RequestError(Exception):
    """A request the worker understood but cannot carry out (reported, worker survives)."""


def _write_all(fd, data):
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _read_exact(fd, n):
    parts, got = [], 0
    while got < n:
        b = os.read(fd, n - got)
        if not b:
            return None
        parts.append(b)
        got += len(b)
    return b"".join(parts)


def _send_pipe(fd, header, arrays):
    jb, blob = protocol.encode(header, arrays)
    _write_all(fd, struct.pack("<QQ", len(jb), len(blob)) + jb + blob)


def _recv_pipe(fd):
    head = _read_exact(fd, 16)
    if head is None:
        return None
    jl, bl = struct.unpack("<QQ", head)
    return protocol.decode(_read_exact(fd, jl), _read_exact(fd, bl) if bl else b"")


class Worker:
    def __init__(self, chan, worker_id):
        self.chan = chan
        self.id = worker_id
        self.scenes = []          # YADE scene index of each hosted RVE
        self.solid = []           # ... and its solid area (the radii never change)
        self.k = 1e5
        self.min_steps = 2
        self.max_unbalanced = 1e300   # relax above this unbalanced-force ratio ...
        self.max_relax = 0            # ... for at most this many extra DEM steps
        self.skip_below = 0.0         # continue trials: an RVE whose change is this small keeps its answer
        self.probe = 0.0              # > 0: finite-difference tangent with probes of this strain
        self.refresh = "trial"        # "step": a continued trial keeps the first trial's tangent
        self.child = None         # (pid, command fd, result fd) of the pending trial

    # --- RVE operations (run in the process that holds the scenes) ---
    def _load(self, h):
        paths = h.get("paths")
        if not isinstance(paths, list) or not paths or not all(isinstance(p, str) for p in paths):
            raise RequestError("load: 'paths' must be a non-empty list of packing files, one per RVE")
        for p in paths:
            if not os.path.isfile(p):
                raise RequestError(f"load: packing file {p!r} does not exist")
        self._set_stepping(h)
        if self.scenes:  # a new deal or a checkpoint's packings go to new workers (RvePool.load_state)
            raise RequestError(f"load: this worker already holds {len(self.scenes)} RVEs (a worker loads once)")
        self.scenes = [O.addScene() for _ in paths]
        # own: packings this run wrote (a checkpoint): the driver keeps its own stress and tangent
        # and checked their time step when the run began, so they are read and nothing more
        own = bool(h.get("own"))
        stress, tangent, dt, dt_limit, solid = [], [], [], [], []
        for idx, p in zip(self.scenes, paths):
            O.switchToScene(idx)
            try:
                O.load(p)
            except Exception as exc:  # YADE's own words are C++ internals (basic_string::...)
                raise RequestError(f"load: {p} is not a YADE packing ({type(exc).__name__}: {exc})") from None
            if len(O.bodies) == 0 or not O.periodic or any("z" not in b.state.blockedDOFs for b in O.bodies):
                raise RequestError(f"load: {p} is not a 2D periodic packing of disks (its bodies must have the "
                                   "z translation blocked, as yade_scripts.prepare_rve makes them)")
            solid.append(dem.solid_area())
            if own:
                continue
            dt.append(O.dt)
            dt_limit.append(dem.stable_timestep())
            # Right after a frictionless consolidation no contact carries shear force,
            # and YADE's getStressAndTangent then leaves out every k_t term; eq. (1)
            # itself has them, so the committed tangent at load comes from eq. (1).
            c = dem.contact_arrays()
            stress.append(dem.stress())
            tangent.append(dem.tangent_eq1(c, dem.volume()))
        self.solid = solid
        if own:
            return {"count": len(paths)}, {}
        return {"count": len(paths)}, {"stress": np.array(stress), "tangent": np.array(tangent),
                                       "dt": np.array(dt), "dt_limit": np.array(dt_limit)}

    def _set_stepping(self, h):
        k, m = h.get("dem_steps_per_strain", self.k), h.get("min_dem_steps", self.min_steps)
        u, r = h.get("max_unbalanced", self.max_unbalanced), h.get("max_relax_steps", self.max_relax)
        skip, probe = h.get("skip_below", self.skip_below), h.get("probe_strain", self.probe)
        refresh = h.get("tangent_refresh", self.refresh)
        values = {"dem_steps_per_strain": k, "min_dem_steps": m, "max_unbalanced": u, "max_relax_steps": r,
                  "skip_strain_change": skip, "tangent_refresh": refresh}
        if probe != 0:  # 0: no probes (not the perturbation tangent)
            values["probe_strain"] = probe
        try:  # the one validator of these values (a driver sends them checked already)
            cases.check_section("material", values)
        except cases.CaseError as exc:
            raise RequestError(str(exc)) from None
        self.k, self.min_steps, self.max_unbalanced, self.max_relax = float(k), m, float(u), r
        self.skip_below, self.probe, self.refresh = float(skip), float(probe), refresh

    def _check_strain(self, arrays):
        de = arrays.get("dstrain")
        if de is None or de.shape != (len(self.scenes), 3) or de.dtype.kind != "f":
            shape = None if de is None else de.shape
            raise RequestError(f"trial: 'dstrain' must be a float array of shape ({len(self.scenes)}, 3), got {shape}")
        if not np.all(np.isfinite(de)):
            raise RequestError("trial: 'dstrain' contains NaN or inf")
        if np.abs(de).max(initial=0.0) > MAX_STRAIN:  # k x strain DEM steps: it would never end
            raise RequestError(f"trial: 'dstrain' holds a component above {MAX_STRAIN} (one trial)")
        return de

    def _probe_tangent(self, rves, direction):
        """Finite-difference tangent of the trial state of the given RVEs: column c is the stress
        change a probe of self.probe along Mandel component c causes, signed as the trial's
        increment (the loading branch of an incrementally nonlinear packing; compression where
        it is zero), less the change the same steps bring without a probe (a trial state is not
        at rest). Each run is in a forked copy, so the trial state is untouched."""
        sign = np.where(direction[rves] > 0, 1.0, -1.0)
        tangent = np.empty((len(rves), 3, 3))
        steps, base = 0, None
        for c in (None, 0, 1, 2):
            res_r, res_w = os.pipe()
            pid = os.fork()
            if pid == 0:
                os.close(res_r)
                try:
                    probed = np.empty((len(rves), 3))
                    for i, j in enumerate(rves):
                        O.switchToScene(self.scenes[j])
                        d = np.zeros(3)
                        if c is not None:
                            d[c] = sign[i, c] * self.probe
                        n = dem.apply_strain(d, self.k, self.min_steps,
                                             steps=dem.dem_steps_for(np.full(3, self.probe), self.k, self.min_steps))
                        probed[i] = dem.stress()
                    _send_pipe(res_w, {"steps": n}, {"stress": probed})
                finally:
                    os._exit(0)
            os.close(res_w)
            msg = _recv_pipe(res_r)
            os.close(res_r)
            os.waitpid(pid, 0)
            if msg is None:
                raise RuntimeError("a tangent probe crashed")
            steps += msg[0]["steps"]
            if c is None:
                base = msg[1]["stress"]
                continue
            tangent[:, :, c] = (msg[1]["stress"] - base) / (sign[:, c:c + 1] * self.probe)
        return tangent, steps

    def _compute_trial(self, de, previous=None, direction=None, active=None, tangent=None, rate=None):
        """Apply de[j] to every RVE j; with ``previous`` (the last trial's output), an RVE
        whose de[j] is within skip_below of zero is not stepped and keeps its previous answer.
        An RVE outside ``active`` (default all) is not stepped and answers NaN: the driver
        answers for it with a cheap model (material.surrogate_ratio).
        ``direction`` (the trial's whole increment, default de) signs the tangent probes.
        ``tangent`` (m, 3, 3): answer with it instead of a new one (tangent_refresh "step").
        ``rate`` (m,): each RVE's DEM steps per unit strain (default the load request's k).
        Returns (head, out, stepped) with stepped the mask of RVEs that were run."""
        direction = de if direction is None else direction
        m = len(self.scenes)
        out = {"stress": np.empty((m, 3)), "tangent": np.empty((m, 3, 3)), "dem_steps": np.empty(m, dtype=np.int64),
               "unbalanced": np.empty(m), "contacts": np.empty(m, dtype=np.int64)}
        stepped = np.ones(m, dtype=bool) if active is None else active.copy()
        if previous is not None and self.skip_below > 0:
            stepped &= np.max(np.abs(de), axis=1) > self.skip_below
        t0 = time.perf_counter()
        dem_time = 0.0
        for j, idx in enumerate(self.scenes):
            if not stepped[j]:
                if active is not None and not active[j]:
                    out["stress"][j], out["tangent"][j], out["unbalanced"][j], out["contacts"][j] = np.nan, np.nan, 0, -1
                else:
                    for k in ("stress", "tangent", "unbalanced", "contacts"):
                        out[k][j] = previous[k][j]
                out["dem_steps"][j] = 0
                continue
            O.switchToScene(idx)
            t = time.perf_counter()
            n = dem.apply_strain(de[j], self.k if rate is None else float(rate[j]), self.min_steps)
            # a rearrangement inside the RVE (a force chain buckling) can leave it out of
            # equilibrium: relax at zero strain rate, in chunks, only while it stays so
            extra, unb = 0, dem.utils.unbalancedForce()
            while extra < self.max_relax and unb > self.max_unbalanced:
                dem.run_steps(RELAX_CHUNK)
                extra += RELAX_CHUNK
                unb = dem.utils.unbalancedForce()
            out["dem_steps"][j] = n + extra
            out["unbalanced"][j] = unb
            dem_time += time.perf_counter() - t
            out["stress"][j], out["tangent"][j] = dem.stress_and_tangent_yade()
            out["contacts"][j] = O.interactions.countReal()
        if tangent is not None:
            out["tangent"][:] = tangent
        elif self.probe > 0 and stepped.any():
            t = time.perf_counter()
            out["tangent"][stepped], probe_steps = self._probe_tangent(np.flatnonzero(stepped), direction)
            out["dem_steps"][stepped] += probe_steps
            dem_time += time.perf_counter() - t
        head = {"dem_seconds": dem_time, "trial_seconds": time.perf_counter() - t0, "skipped": int(m - stepped.sum())}
        return head, out, stepped

    def _state(self, h):
        m = len(self.scenes)
        out = {"void_ratio": np.empty(m), "coordination": np.empty(m), "fabric": np.empty((m, 3)),
               "rotation": np.empty(m), "contacts": np.empty(m, dtype=np.int64)}
        for j, idx in enumerate(self.scenes):
            O.switchToScene(idx)
            out["void_ratio"][j] = dem.void_ratio(self.solid[j])
            out["coordination"][j], out["contacts"][j] = dem.coordination()
            out["fabric"][j] = dem.fabric_mandel()
            out["rotation"][j] = dem.mean_rotation()
        return {}, out

    def _save(self, h):
        items = h.get("items")
        if not isinstance(items, list):
            raise RequestError("save: 'items' must be a list of [local index, path]")
        for it in items:
            if not (isinstance(it, list) and len(it) == 2 and isinstance(it[0], int)
                    and 0 <= it[0] < len(self.scenes) and isinstance(it[1], str)):
                raise RequestError(f"save: bad item {it!r} (this worker holds {len(self.scenes)} RVEs)")
        # this process holds the committed scenes (a pending trial lives in its child, which goes on).
        # A run goes on from these files, in new workers (RvePool.load_state), not from the scenes: a
        # scene holds state that O.save leaves out (the collider's), and a resume from the files must
        # see what the run went on with; read back in place, scenes step slower after each reload
        for j, path in items:
            O.switchToScene(self.scenes[j])
            tmp = path + ".part" + os.path.splitext(path)[1]
            O.save(tmp)
            os.replace(tmp, path)
        return {"saved": len(items)}, {}

    # --- fork-based trial / commit ---
    def _discard_child(self):
        if self.child is not None:
            pid, cmd, res = self.child
            self.child = None
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.close(cmd)
            os.close(res)
            os.waitpid(pid, 0)

    def _child_loop(self, de, active, rate, cmd_r, res_w):
        """Body of a trial child: compute, report, then wait for commit, another trial or the end."""
        applied, out, first = np.zeros_like(de), None, None
        while True:
            try:
                head, out, stepped = self._compute_trial(de - applied, out, direction=de, active=active,
                                                         tangent=first, rate=rate)
                if self.refresh == "step" and first is None:
                    first = out["tangent"].copy()
                # a skipped RVE's change is not applied: it adds up until it is worth a run
                applied[stepped] = de[stepped]
            except Exception as exc:  # reported to the driver by the parent
                head, out = {"error": f"{type(exc).__name__}: {exc}"}, {}
            _send_pipe(res_w, head, out)
            msg = _recv_pipe(cmd_r)
            if msg is None or msg[0].get("cmd") not in ("commit", "continue"):
                os._exit(0)
            if msg[0]["cmd"] == "continue":
                de, active, rate = msg[1]["dstrain"], msg[1].get("active"), msg[1].get("rate")
                active = None if active is None else active.astype(bool)  # bools travel as uint8
                continue
            os.close(cmd_r)
            os.close(res_w)
            # promoted: take over the connection where the old server left it
            c = msg[0]
            self.chan.sent, self.chan.received = c["sent"], c["received"]
            raise _Promoted(c["reply_id"])

    def _trial(self, h, arrays):
        """A trial of de (from the committed state). With continue=true and a pending
        trial, that trial's child applies only the change of de on top of its own state
        (cheaper, path-dependent); otherwise a fresh child forks from the committed state.
        The stepping parameters are those the load request set."""
        de = self._check_strain(arrays)
        active = arrays.get("active")  # bools travel as uint8
        if active is not None:
            if active.shape != (len(self.scenes),) or active.dtype != np.uint8 or active.max(initial=0) > 1:
                raise RequestError(f"trial: 'active' must be a bool array of shape ({len(self.scenes)},)")
            active = active.astype(bool)
        rate = arrays.get("rate")
        top = cases.RATE_FACTOR * self.k
        if rate is not None and (rate.shape != (len(self.scenes),) or rate.dtype.kind != "f"
                                 or not np.all((rate > 0) & (rate <= top))):
            raise RequestError(f"trial: 'rate' must be a float array of shape ({len(self.scenes)},) of DEM steps "
                               f"per unit strain in (0, {top:g}] ({cases.RATE_FACTOR:g} x the load request's k)")
        t0 = time.perf_counter()
        if h.get("continue") and self.child is not None:
            sent = {"dstrain": de, "active": active, "rate": rate}
            _send_pipe(self.child[1], {"cmd": "continue"}, {k: v for k, v in sent.items() if v is not None})
            t1 = t2 = time.perf_counter()
        else:
            self._discard_child()
            res_r, res_w = os.pipe()
            cmd_r, cmd_w = os.pipe()
            t1 = time.perf_counter()
            pid = os.fork()
            if pid == 0:
                os.close(res_r)
                os.close(cmd_w)
                self._child_loop(de, active, rate, cmd_r, res_w)
            t2 = time.perf_counter()
            os.close(res_w)
            os.close(cmd_r)
            self.child = (pid, cmd_w, res_r)
        msg = _recv_pipe(self.child[2])
        if msg is None:
            self._discard_child()
            raise RequestError("trial: the DEM computation crashed (the committed state is intact)")
        head, out = msg
        if "error" in head:
            self._discard_child()
            raise RequestError("trial: " + head["error"])
        head.update(discard_seconds=t1 - t0, fork_seconds=t2 - t1)
        return head, out

    def _commit(self, h):
        if self.child is None:
            raise RequestError("commit: there is no trial to commit")
        _send_pipe(self.child[1], {"cmd": "commit", "sent": self.chan.sent, "received": self.chan.received,
                         "reply_id": h.get("id")}, {})
        # the child now owns the connection; this process must not touch it again
        os._exit(0)

    def serve(self):
        handlers = {"load": lambda h, a: self._load(h), "state": lambda h, a: self._state(h),
                    "save": lambda h, a: self._save(h), "trial": self._trial}
        while True:
            try:
                h, arrays = self.chan.recv()
            except protocol.PeerClosed:
                return 0
            except protocol.ProtocolError as exc:
                # framing can no longer be trusted: say why and leave
                try:
                    self.chan.send({"op": "error", "error": str(exc), "fatal": True, "pid": os.getpid()})
                except OSError:
                    pass
                print(f"worker {self.id}: {exc}", file=sys.stderr)
                return 3
            op, rid = h.get("op"), h.get("id")
            reply = {"op": "ok", "id": rid, "pid": os.getpid()}
            try:
                if op == "shutdown":
                    self._discard_child()
                    self.chan.send(reply)
                    return 0
                if op == "commit":
                    self._commit(h)
                if op not in handlers:
                    raise RequestError(f"unknown operation {op!r}")
                if op != "trial" and not self.scenes and op != "load":
                    raise RequestError(f"{op}: no RVEs loaded")
                head, out = handlers[op](h, arrays)
                reply.update(head)
                self.chan.send(reply, out)
            except _Promoted as p:
                self.child = None
                self.chan.send({"op": "ok", "id": p.reply_id, "pid": os.getpid()})
            except RequestError as exc:
                self.chan.send({"op": "error", "id": rid, "error": str(exc), "pid": os.getpid()})
            except Exception as exc:
                traceback.print_exc()
                self.chan.send({"op": "error", "id": rid, "error": f"{type(exc).__name__}: {exc}", "pid": os.getpid()})


class _Promoted(Exception):
    def __init__(self, reply_id):
        self.reply_id = reply_id


def main(argv=None):
    ap = argparse.ArgumentParser(prog="rve_worker", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--connect", required=True, help="driver address HOST:PORT")
    ap.add_argument("--worker", default=str(os.getpid()), help="worker id announced to the driver")
    ap.add_argument("--max-message", type=int, default=protocol.MAX_BLOB, help="largest accepted message body (bytes)")
    a = ap.parse_args(argv)
    # the driver decides when workers stop: a Ctrl-C, or a batch scheduler's warning signal
    # (Slurm's --signal may reach every process of a job step), is for the driver
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGUSR1, signal.SIG_IGN)
    try:
        secret = protocol.secret_from_env()
        chan = protocol.Channel(protocol.connect(a.connect), max_blob=a.max_message)
        protocol.worker_handshake(chan, secret, a.worker)
    except (protocol.ProtocolError, OSError) as exc:
        print(f"worker {a.worker}: cannot join the driver at {a.connect}: {exc}", file=sys.stderr)
        return 2
    return Worker(chan, a.worker).serve()


if __name__ == "__main__":
    sys.exit(main())
