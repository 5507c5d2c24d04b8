"""RvePool: a material point made of YADE RVEs served by persistent worker processes.

The pool listens on a loopback TCP port (or a given address), starts W worker
processes (``python -m yade_scripts.rve_worker``) that connect back and prove
the run's secret, deals the RVEs out among them round-robin, and then scatters one
batched request per worker and gathers the replies in Gauss-point order.
It implements the material interface of ``multiscale.material``.
"""
import heapq
import logging
import os
import selectors
import signal
import socket
import subprocess
import sys
import time

import numpy as np

from multiscale import cases, protocol
from multiscale.material import Material, MaterialError, TrialError, check_strain_increment
from multiscale.tensors import largest_component, mean_and_deviatoric, stress_ratio

log = logging.getLogger("multiscale")


SECANT_RANGE = (0.02, 1.0)  # the cheap model's fitted stiffness factor, bounded
# reply_timeout 0: a worker is hung when it takes this many times the slowest answer so far, and
# at least the floor (a relaxing RVE may take 20 000 DEM steps; a load reads every packing)
TIMEOUT_FACTOR, TIMEOUT_FLOOR = 20.0, 120.0
HANDSHAKE_TIMEOUT = 5.0  # s for a connecting worker to prove the secret
# the largest strain component one trial may carry: a diverging iterate would otherwise have every
# RVE run k x strain DEM steps (a smaller increment is the cure)
MAX_TRIAL_STRAIN = 0.5


class WorkerError(RuntimeError):
    """A worker died, timed out or reported an error (``reports``: the workers' own messages)."""

    def __init__(self, message, reports=()):
        super().__init__(message)
        self.reports = list(reports)


def deal(n_items, n_parts):
    """The items of each part, dealt round-robin (item i to part i mod n_parts): the RVEs
    that work hardest (in a shear band, under a footing) lie together in Gauss-point order,
    and contiguous blocks gave one worker most of them."""
    return [np.arange(w, n_items, n_parts) for w in range(n_parts)]


def deal_by_cost(cost, n_parts):
    """The items of each part, dealt by cost: the dearest first, each to the part with the least
    cost so far (ties to the lower index: the same costs give the same deal)."""
    heap = [(0.0, w) for w in range(n_parts)]
    parts = [[] for _ in range(n_parts)]
    for i in np.argsort(-np.asarray(cost, dtype=float), kind="stable"):
        load, w = heapq.heappop(heap)
        parts[w].append(int(i))
        heapq.heappush(heap, (load + float(cost[i]), w))
    return [np.array(sorted(p), dtype=np.int64) for p in parts]


REBALANCE_GAIN = 0.05  # re-deal when the slowest worker's share of the last step drops this much


def better_deal(cost, parts):
    """A deal by cost (deal_by_cost) if it makes the largest part's cost REBALANCE_GAIN smaller
    than under the given deal; else None."""
    cost = np.asarray(cost, dtype=float)
    if len(parts) < 2 or cost.sum() <= 0:
        return None
    new = deal_by_cost(cost, len(parts))
    now, then = (max(cost[p].sum() for p in d) for d in (parts, new))
    return new if then < (1 - REBALANCE_GAIN) * now else None


def inertial_rate(k, initial_stress, stress):
    """DEM steps per unit strain for each RVE that keep its inertial number what k gives at its
    initial mean stress p0: I = (strain rate) d sqrt(rho/p), so k sqrt(p0/p). A more loaded RVE
    may strain faster, a looser one slower; bounded to k/F..kF (F = cases.RATE_FACTOR), and an RVE
    without compression gets kF."""
    p0 = -mean_and_deviatoric(initial_stress)[0]
    p = -mean_and_deviatoric(stress)[0]
    f = cases.RATE_FACTOR
    ratio = np.divide(p0, p, out=np.full_like(p, f * f), where=p > 0)
    return k * np.sqrt(np.clip(ratio, 1 / f ** 2, f ** 2))


def _group_alive(pgid):
    """True while a process of the group still runs (zombies do not count)."""
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                return True
    return False


def _project_root():
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def spawn_worker(python, address, worker, secret, preexec=None, drop_env=()):
    """Start one worker process that connects to the driver at address. Its own session: a
    Ctrl-C in the terminal reaches the driver only, which then stops the workers; the group id
    outlives the pid, which changes at commits."""
    env = {k: v for k, v in os.environ.items() if k not in drop_env}
    env[protocol.SECRET_ENV] = secret
    env["PYTHONPATH"] = os.pathsep.join([_project_root()] + [p for p in [env.get("PYTHONPATH")] if p])
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[v] = "1"
    return subprocess.Popen([python, "-m", "yade_scripts.rve_worker", "--connect", address, "--worker", str(worker)],
                            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=preexec)


def kill_groups(procs):
    """Kill the process groups of these workers (None: not ours) and wait until they are empty:
    a worker promoted at a commit is not our child, but keeps the group."""
    procs = [p for p in procs if p is not None]
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
    deadline = time.monotonic() + 5.0
    for p in procs:
        while time.monotonic() < deadline and _group_alive(p.pid):
            time.sleep(0.01)


class RvePool(Material):
    def __init__(self, packing, n_points, workers=None, dem_steps_per_strain=1e5, min_dem_steps=2,
                 trial_mode="rollback", max_unbalanced=0.02, max_relax_steps=1000, tangent="kr", probe_strain=1e-4, skip_below=0.0,
                 surrogate_ratio=0.0, surrogate_refresh=1e-3, tangent_refresh="trial", reply_timeout=0.0,
                 rebalance=False, strain_rate="constant", host="127.0.0.1", remote=None,
                 start_timeout=120.0, python=None):
        """trial_mode "rollback": every trial starts from the committed state (exact);
        "continue": a trial within a load step continues the previous one, applying only
        the change of the increment (cheaper, path-dependent); rollback() restarts.
        max_unbalanced: the quasi-static check. An RVE left with a larger unbalanced-force
        ratio by its strain increment relaxes at zero strain rate for up to max_relax_steps
        extra DEM steps; if it is still out of equilibrium the trial raises MaterialError
        (a smaller increment would not help: the strain rate, set by dem_steps_per_strain,
        is the cause).
        tangent "kr": each trial's Kruyt-Rothenburg tangent; "initial": the tangent every RVE had
        when it was loaded, kept for the whole run (no contact-list work, a constant stiffness);
        "perturbation": measured on each trial state by three probes of probe_strain less a
        probe-free run (4 extra DEM runs of k * probe_strain + 1 steps per RVE and trial, each in
        a forked copy).
        skip_below: continue trials only; an RVE whose strain increment changed by at most this
        (largest Mandel component) since it last ran is not stepped and keeps its answer.
        surrogate_ratio > 0: mixed fidelity (cases.Material says how); 0: every RVE runs."""
        # the one validator of these values (a ValueError naming material.<key>)
        cases.check_section("material", dict(
            dem_steps_per_strain=dem_steps_per_strain, min_dem_steps=min_dem_steps, trial_mode=trial_mode,
            max_unbalanced=max_unbalanced, max_relax_steps=max_relax_steps, tangent=tangent,
            probe_strain=probe_strain, skip_strain_change=skip_below, surrogate_ratio=surrogate_ratio,
            surrogate_refresh=surrogate_refresh, tangent_refresh=tangent_refresh, reply_timeout=reply_timeout,
            strain_rate=strain_rate))
        self.strain_rate = strain_rate
        self.reply_timeout, self._slowest = float(reply_timeout), 0.0
        if tangent_refresh != "trial" and trial_mode != "continue":
            raise cases.CaseError("material.tangent_refresh must be 'trial' unless material.trial_mode is 'continue'")
        self.surrogate_ratio, self.surrogate_refresh = float(surrogate_ratio), float(surrogate_refresh)
        if skip_below > 0 and trial_mode != "continue":
            raise cases.CaseError("material.skip_strain_change must be 0 unless material.trial_mode is 'continue'")
        self.skip_below = float(skip_below)
        self.tangent_kind = tangent
        self.probe_strain = float(probe_strain)
        self.max_relax_steps = max_relax_steps
        self.max_unbalanced = float(max_unbalanced)
        self.trial_mode = trial_mode
        if int(n_points) < 1:
            raise ValueError(f"n_points must be >= 1, got {n_points}")
        self.n_points = int(n_points)
        paths = [packing] * self.n_points if isinstance(packing, (str, os.PathLike)) else list(packing)
        if len(paths) != self.n_points:
            raise ValueError(f"packing: got {len(paths)} files for {self.n_points} RVEs")
        paths = [os.path.abspath(os.fspath(p)) for p in paths]
        for p in sorted(set(paths)):
            if not os.path.isfile(p):
                raise FileNotFoundError(f"RVE packing file {p} does not exist (make rve prepares it)")
        workers = workers or os.cpu_count() or 1
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.n_workers = min(int(workers), self.n_points)
        self.k, self.min_steps = float(dem_steps_per_strain), int(min_dem_steps)
        self.rebalance = bool(rebalance)
        self._set_parts(deal(self.n_points, self.n_workers))
        self.remote = remote  # multiscale.mpi.Ranks: workers on other MPI ranks too
        self.secret = protocol.new_secret()
        self.procs, self.chans, self.pids = [], [], []
        self.diagnostics = {}
        self.timing = dict.fromkeys(("dem_seconds", "trial_seconds", "discard_seconds", "fork_seconds",
                                     "wall_seconds", "commit_seconds"), 0.0)
        # trial_seconds_max: the slowest worker's time summed over trials (the wait), beside
        # trial_seconds summed over workers: their ratio over n_workers is the load balance
        self.timing.update(trials=0, commits=0, skipped=0, trial_seconds_max=0.0, rebalances=0, respawns=0,
                           respawn_seconds=0.0)
        self._rid = 0
        self._closed = False
        self._trial = None
        self._fresh = True  # the next trial must start from the committed state
        self._launch = (host, start_timeout, python or sys.executable)  # what load_state starts again
        self._stepping = {"dem_steps_per_strain": self.k, "min_dem_steps": self.min_steps,
                          "max_unbalanced": self.max_unbalanced, "max_relax_steps": self.max_relax_steps,
                          "skip_below": self.skip_below, "tangent_refresh": tangent_refresh,
                          "probe_strain": self.probe_strain if tangent == "perturbation" else 0.0}
        try:
            self._start(*self._launch)
            try:
                reply = self._gather(self._scatter("load", [(dict(self._stepping, paths=[paths[i] for i in part]),
                                                             None) for part in self.parts]))
            except WorkerError as exc:
                bad = [r for r in exc.reports if r.startswith("load: ") and " is not a " in r]
                if bad:  # the packing, not the worker: a ValueError, as an unstable time step is
                    raise ValueError(bad[0][len("load: "):]) from None
                raise
            self.stress, self.tangent = reply["stress"], reply["tangent"]
            self.initial_tangent = self.tangent.copy()
            self._check_timestep(reply, paths)
            # mixed fidelity: each RVE's answer when it last ran, and the strain the cheap model
            # took for it since (committed values)
            self.rve_stress, self.rve_tangent = self.stress.copy(), self.tangent.copy()
            self.initial_stress = self.stress.copy()
            self.secant = np.full(self.n_points, np.nan)  # fitted at each run; NaN: not run yet
            self.rve_strain = np.zeros((self.n_points, 3))  # all the strain each RVE has been given
            self.lag = np.zeros((self.n_points, 3))
            self._dem = None  # the points run by their RVE in this step (it only grows inside a step)
            self._acc_steps = np.zeros(self.n_points, dtype=np.int64)  # DEM steps of this step so far
            self.step_dem_steps = np.zeros(self.n_points, dtype=np.int64)  # ... of the committed step
            self.step_surrogate = np.zeros(self.n_points, dtype=bool)
        except BaseException:
            self.close()
            raise

    def _set_parts(self, parts):
        self.parts = parts
        self._order = np.concatenate(parts)  # Gauss point of each gathered row
        self._where = {int(i): (w, j) for w, p in enumerate(parts) for j, i in enumerate(p)}

    # --- process management ---
    def _start(self, host, timeout, python):
        lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            lsock.bind((self.remote.listen if self.remote else host, 0))
            lsock.listen(self.n_workers)
            address = self.address = "%s:%d" % lsock.getsockname()
            local = [w for w in range(self.n_workers) if not self.remote or self.remote.rank_of(w) == 0]
            self.procs = [spawn_worker(python, address, w, self.secret) if w in local else None
                          for w in range(self.n_workers)]
            if self.remote:
                self.remote.start(address, self.secret, self.n_workers)
            self.chans = [None] * self.n_workers
            self.pids = [p.pid if p else None for p in self.procs]
            deadline = time.monotonic() + timeout
            while any(c is None for c in self.chans):
                left = deadline - time.monotonic()
                for w, p in enumerate(self.procs):
                    if self.chans[w] is None and p is not None and p.poll() is not None:
                        raise WorkerError(f"RVE worker {w} exited with code {p.returncode} before connecting")
                if left <= 0:
                    missing = [w for w, c in enumerate(self.chans) if c is None]
                    raise WorkerError(f"RVE workers {', '.join(self._named(w) for w in missing[:3])}"
                                      f"{' ...' if len(missing) > 3 else ''} did not connect within {timeout:.0f} s")
                lsock.settimeout(min(left, 1.0))
                try:
                    sock, _ = lsock.accept()
                except socket.timeout:
                    continue
                # a peer that connects and says nothing holds the accept loop this long at most
                sock.settimeout(min(HANDSHAKE_TIMEOUT, max(left, 0.1)))
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                chan = protocol.Channel(sock)
                try:
                    wid = protocol.driver_handshake(chan, self.secret)
                    w = int(wid)
                    if not 0 <= w < self.n_workers or self.chans[w] is not None:
                        raise protocol.ProtocolError(f"unexpected worker id {wid!r}")
                except (protocol.ProtocolError, ValueError, OSError) as exc:
                    log.warning("refused a connection: %s", exc)
                    chan.close()
                    continue
                sock.settimeout(None)
                self.chans[w] = chan
        finally:
            lsock.close()

    def _named(self, w):
        return f"{w} ({self.remote.where(w)})" if self.remote else str(w)

    def _describe(self, w):
        p = self.parts[w].tolist()
        rves = ", ".join(map(str, p)) if len(p) <= 4 else f"{p[0]}, {p[1]}, ..., {p[-1]}"
        where = f"{self.remote.where(w)}, " if self.remote else ""
        return f"RVE worker {w} ({where}pid {self.pids[w]}, RVEs {rves})"

    def _gather(self, reply):
        """Every array of the workers' replies, in Gauss-point order."""
        out = {}
        for k in reply[0][1]:
            rows = np.concatenate([r[1][k] for r in reply])
            out[k] = np.empty_like(rows)
            out[k][self._order] = rows
        return out

    def _scatter(self, op, requests):
        """Send one request per worker, then gather all replies (workers compute meanwhile)."""
        if self._closed:
            raise WorkerError("the RVE pool is closed")
        self._rid += 1
        for w, (head, arrays) in enumerate(requests):
            h = dict(head, op=op, id=self._rid)
            try:
                self.chans[w].send(h, arrays)
            except OSError as exc:
                raise WorkerError(f"{self._describe(w)} is gone ({exc}) during '{op}'") from None
        replies, errors = [None] * len(requests), {}
        limit = self.reply_timeout or max(TIMEOUT_FLOOR, TIMEOUT_FACTOR * self._slowest,
                                          len(self.parts[0]) if op == "load" else 0.0)  # ~1 s per packing
        t0 = time.monotonic()
        # replies are read as they come, so that reading one overlaps the others' computing
        # (with many workers the driver's time per message adds up)
        with selectors.DefaultSelector() as sel:
            for w in range(len(requests)):
                sel.register(self.chans[w].sock, selectors.EVENT_READ, w)
            while sel.get_map():
                left = limit - (time.monotonic() - t0)
                ready = sel.select(timeout=left) if left > 0 else []
                if not ready:
                    w = min(k.data for k in sel.get_map().values())
                    raise WorkerError(f"{self._describe(w)} did not answer '{op}' within {limit:.0f} s (hung or "
                                      f"stopped; material.reply_timeout)")
                for key, _ in ready:
                    w = key.data
                    sel.unregister(key.fileobj)
                    replies[w] = self._reply(w, op, left)
                    if replies[w][0].get("op") == "error":
                        errors[w] = str(replies[w][0].get("error"))
        if errors:
            lines = [f"{self._describe(w)}: {e}" for w, e in sorted(errors.items())]
            raise WorkerError(f"'{op}' failed: " + "; ".join(lines), [e for _, e in sorted(errors.items())])
        self._slowest = max(self._slowest, time.monotonic() - t0)
        return replies

    def _reply(self, w, op, left):
        """Worker w's answer to request op, whose frame has begun (the selector said so)."""
        sock = self.chans[w].sock
        try:  # the rest follows at once, unless the worker died in the middle of it
            sock.settimeout(max(left, 1.0))
            h, arrays = self.chans[w].recv()
        except socket.timeout:
            raise WorkerError(f"{self._describe(w)} stopped in the middle of its answer to '{op}'") from None
        except (protocol.ProtocolError, OSError) as exc:
            raise WorkerError(f"{self._describe(w)} died during '{op}': {exc}") from None
        finally:
            sock.settimeout(None)
        self.pids[w] = h.get("pid", self.pids[w])
        if h.get("op") != "error" and h.get("id") != self._rid:
            raise WorkerError(f"{self._describe(w)} answered request {h.get('id')} instead of {self._rid}")
        return h, arrays

    def _check_timestep(self, reply, paths):
        dt, limit = reply["dt"], reply["dt_limit"]
        bad = np.flatnonzero(dt > limit)
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"RVE packing {paths[i]}: its DEM time step {dt[i]:.3g} s is above the stable limit "
                             f"{limit[i]:.3g} s of the packing ({bad.size} RVEs affected); prepare it with a "
                             f"smaller timestep_factor (yade_scripts.prepare_rve --timestep-factor)")

    # --- material interface ---
    def evaluate(self, dstrain):
        de = check_strain_increment(dstrain, self.n_points)
        big = largest_component(de)
        if big.max() > MAX_TRIAL_STRAIN:
            i = int(np.argmax(big))
            raise TrialError(f"a strain increment of {big[i]:.3g} at Gauss point {i} (more than {MAX_TRIAL_STRAIN} "
                             "in one trial)")
        t0 = time.perf_counter()
        head = {"continue": self.trial_mode == "continue" and not self._fresh}
        arrays = {"dstrain": de}
        if self.surrogate_ratio > 0:
            send, guess = self._select(de)
            arrays = {"dstrain": send, "active": self._dem}
        if self.strain_rate == "inertial":  # by the committed state: one rate a step
            arrays["rate"] = inertial_rate(self.k, self.initial_stress, self.stress)
        reply = self._scatter("trial", [(head, {key: a[p] for key, a in arrays.items()}) for p in self.parts])
        self._fresh = False
        wall = time.perf_counter() - t0
        cat = self._gather(reply)
        self.diagnostics = {k: cat[k] for k in ("dem_steps", "unbalanced", "contacts")}
        for k in ("dem_seconds", "trial_seconds", "discard_seconds", "fork_seconds"):
            self.timing[k] += sum(r[0][k] for r in reply)
        self.timing["wall_seconds"] += wall
        self.timing["trial_seconds_max"] += max(r[0]["trial_seconds"] for r in reply)
        self.timing["trials"] += 1
        self.timing["skipped"] += sum(r[0].get("skipped", 0) for r in reply)
        self._acc_steps += cat["dem_steps"]
        if self.tangent_kind == "initial":
            cat["tangent"] = self.initial_tangent
        if self.surrogate_ratio > 0:
            cheap = ~self._dem
            cat["stress"][cheap] = guess[cheap]
            cat["tangent"][cheap] = self.secant[cheap, None, None] * self.rve_tangent[cheap]
        self._trial = (cat["stress"], cat["tangent"])
        unb = cat["unbalanced"]
        apart = np.flatnonzero(np.isnan(unb))  # YADE's ratio is NaN without a single contact
        if apart.size:
            i = int(apart[0])
            raise TrialError(f"{apart.size} RVEs lost every contact in the trial (first at Gauss point {i}, "
                             f"strain increment {de[i].round(6).tolist()})")
        bad = np.flatnonzero(~(unb <= self.max_unbalanced))
        if bad.size:
            i = int(bad[np.argmax(np.nan_to_num(unb[bad], nan=np.inf))])
            raise MaterialError(
                f"{bad.size} RVEs are not quasi-static after the trial (unbalanced-force ratio up to {unb[i]:.3g} "
                f"at Gauss point {i}, allowed material.max_unbalanced = {self.max_unbalanced:g}, "
                f"{int(cat['dem_steps'][i])} DEM steps, relaxation included): raise material.dem_steps_per_strain "
                f"(now {self.k:g}) or material.max_relax_steps (now {self.max_relax_steps})")
        return cat["stress"].copy(), cat["tangent"].copy()

    def _select(self, de):
        """Mixed fidelity: which points run their RVE in this trial, the strain they are sent
        (everything since the RVE last ran), and the cheap model's stress for all."""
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
        """Drop the pending trial: the next evaluate starts from the committed state
        (the workers learn it with that trial, no message of its own)."""
        self._fresh = True
        self._trial = None

    def commit(self):
        if self._trial is None:
            raise RuntimeError("commit() before any evaluate()")
        t0 = time.perf_counter()
        self._scatter("commit", [({}, None)] * self.n_workers)
        self.timing["commit_seconds"] += time.perf_counter() - t0
        for p in self.procs:  # the first generation exits at its first commit: reap it
            if p is not None and p.returncode is None:
                try:  # it has handed over and is leaving (its child answered): a moment at most
                    p.wait(timeout=1.0)
                except subprocess.TimeoutExpired:
                    pass
        self.timing["commits"] += 1
        self.stress, self.tangent = self._trial
        self.step_dem_steps, self._acc_steps = self._acc_steps, np.zeros(self.n_points, dtype=np.int64)
        if self.surrogate_ratio > 0:
            ran = self._dem
            # the cheap model of a point is its RVE's last tangent scaled by a secant factor fitted
            # to everything that RVE has done since the start: the Kruyt-Rothenburg tangent holds
            # every contact stiff, and a packing that slides answers softer (over all of its strain,
            # not the last step's, so that the DEM's noise on small increments does not set it)
            self.rve_strain[ran] += self._total[ran]
            de, ds = self.rve_strain[ran], self.stress[ran] - self.initial_stress[ran]
            stiff = np.einsum("ni,nij,nj->n", de, self.tangent[ran], de)
            work = np.einsum("ni,ni->n", ds, de)
            fit = np.divide(work, stiff, out=np.ones_like(work), where=stiff > 0)
            self.secant[ran] = np.clip(fit, SECANT_RANGE[0], SECANT_RANGE[1])
            self.rve_stress[ran], self.rve_tangent[ran] = self.stress[ran], self.tangent[ran]
            self.lag = np.where(ran[:, None], 0.0, self._total)
            self.step_surrogate, self._dem = ~ran, None
        self._trial = None
        self._fresh = True

    def micro_state(self):
        reply = self._scatter("state", [({}, None)] * self.n_workers)
        out = self._gather(reply)
        out["dem_steps"] = self.step_dem_steps  # of the committed step, every attempt and trial
        if self.surrogate_ratio > 0:
            out["surrogate"] = self.step_surrogate.astype(float)  # 1: answered by the cheap model
        return out

    def save_packings(self, indices, paths):
        """Save the committed packings of the given RVEs (Gauss-point indices) to files; the
        workers go on from memory (a pending trial too)."""
        per_worker = [[] for _ in range(self.n_workers)]
        for i, p in zip(indices, paths):
            if not 0 <= int(i) < self.n_points:
                raise IndexError(f"RVE index {i} out of range 0..{self.n_points - 1}")
            w, local = self._where[int(i)]
            per_worker[w].append([local, os.path.abspath(p)])
        self._scatter("save", [({"items": items}, None) for items in per_worker])

    def save_state(self, directory):
        """Write the committed packings and the driver's arrays into a checkpoint folder. The
        workers hold on to their scenes as they are (not reloaded): the run goes on from the
        folder through load_state (multiscale.checkpoint), as a resume would."""
        paths = [os.path.join(directory, f"rve_{i:05d}.yade.bin") for i in range(self.n_points)]
        self.save_packings(range(self.n_points), paths)
        np.save(os.path.join(directory, "rve_stress.npy"), self.stress)
        np.save(os.path.join(directory, "rve_tangent.npy"), self.tangent)
        np.save(os.path.join(directory, "rve_initial_tangent.npy"), self.initial_tangent)
        np.savez(os.path.join(directory, "rve_surrogate.npz"), rve_stress=self.rve_stress, secant=self.secant,
                 rve_strain=self.rve_strain, initial_stress=self.initial_stress,
                 rve_tangent=self.rve_tangent, lag=self.lag, step_dem_steps=self.step_dem_steps,
                 step_surrogate=self.step_surrogate)

    def load_state(self, directory):
        """Go on from the packings a save_state wrote (a resume, and every checkpoint): new
        worker processes read them, dealt as self.parts.

        Not a reload in place: a process whose scenes read files over their old bodies and
        contacts steps them slower after each reload (they land scattered in its heap). A
        paper-size run that reloaded in place at each of its ten checkpoints took 0.40 ms per DEM
        step over its first ten steps and 0.65 ms over its last ten; resumed from its step-90
        checkpoint, the same last ten steps, bit for bit, took 0.35 ms (docs/speed_accuracy.md,
        section 4)."""
        t0 = time.perf_counter()
        paths = [os.path.join(directory, f"rve_{i:05d}.yade.bin") for i in range(self.n_points)]
        # the tangent the run had, not eq. (1) re-evaluated at load, so a resume repeats the run
        self.stress = np.load(os.path.join(directory, "rve_stress.npy"))
        self.tangent = np.load(os.path.join(directory, "rve_tangent.npy"))
        initial = os.path.join(directory, "rve_initial_tangent.npy")
        if os.path.isfile(initial):  # checkpoints written before the option have none
            self.initial_tangent = np.load(initial)
        with np.load(os.path.join(directory, "rve_surrogate.npz")) as z:
            self.rve_stress, self.rve_tangent, self.lag = z["rve_stress"], z["rve_tangent"], z["lag"]
            self.secant, self.rve_strain, self.initial_stress = z["secant"], z["rve_strain"], z["initial_stress"]
            self.step_dem_steps, self.step_surrogate = z["step_dem_steps"], z["step_surrogate"]
        self._dem, self._acc_steps = None, np.zeros(self.n_points, dtype=np.int64)
        self._trial = None
        self._fresh = True
        parts = better_deal(self.step_dem_steps, self.parts) if self.rebalance else None
        if parts is not None:  # by the last step's DEM steps
            self._set_parts(parts)
            self.timing["rebalances"] += 1
        self._stop_workers()
        self._start(*self._launch)
        self._scatter("load", [(dict(self._stepping, paths=[paths[i] for i in p], own=True), None)
                               for p in self.parts])
        self.timing["respawns"] += 1
        self.timing["respawn_seconds"] += time.perf_counter() - t0
        log.info("RVE workers started afresh from %s (local process groups %s)", os.path.basename(directory),
                 " ".join(str(p.pid) for p in self.procs if p is not None))

    def close(self):
        """Stop every worker: a polite shutdown, then the process groups are killed."""
        if self._closed:
            return
        self._closed = True
        self._stop_workers()

    def _stop_workers(self):
        live = [c for c in self.chans if c is not None]
        for chan in live:  # ask them all first, then collect: they stop in parallel
            try:
                chan.sock.settimeout(2.0)
                chan.send({"op": "shutdown", "id": -1})
            except (OSError, protocol.ProtocolError):
                pass
        for chan in live:
            try:
                chan.recv()
            except (OSError, protocol.ProtocolError):
                pass
            chan.close()
        kill_groups(self.procs)
        if self.remote:
            self.remote.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
