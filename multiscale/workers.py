"""A group of worker processes that serve a run's items (its RVEs), dealt out among them.

The group listens on a loopback TCP port (or a given address), starts W worker processes
(``python -m yade_scripts.rve_worker``) that connect back and prove the run's secret, and then
scatters one batched request per worker and gathers the replies in item order. It knows
nothing of what the items compute: requests and replies are protocol frames (a header and named
arrays), and a reply's rows are put back in item order by the deal.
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

from multiscale import protocol

log = logging.getLogger("multiscale")

# reply_timeout 0: a worker is hung when it takes this many times the slowest answer so far, and
# at least the floor (a relaxing RVE may take 20 000 DEM steps; a load reads every packing)
TIMEOUT_FACTOR, TIMEOUT_FLOOR = 20.0, 120.0
HANDSHAKE_TIMEOUT = 5.0  # s for a connecting worker to prove the secret
REBALANCE_GAIN = 0.05  # re-deal when the slowest worker's share of the last step drops this much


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


def better_deal(cost, parts):
    """A deal by cost (deal_by_cost) if it makes the largest part's cost REBALANCE_GAIN smaller
    than under the given deal; else None."""
    cost = np.asarray(cost, dtype=float)
    if len(parts) < 2 or cost.sum() <= 0:
        return None
    new = deal_by_cost(cost, len(parts))
    now, then = (max(cost[p].sum() for p in d) for d in (parts, new))
    return new if then < (1 - REBALANCE_GAIN) * now else None


def fewest_moves(cost, parts):
    """Items to move between parts, [(item, from part, to part), ...], that make the largest part's
    cost REBALANCE_GAIN smaller, chosen greedily: each move takes from the dearest part to the
    cheapest the item whose cost is nearest half their gap (ties to the lower index: the same costs
    give the same moves), until the dearest is within REBALANCE_GAIN of the mean. An item moves once
    at most: an item whose cost equals the gap to rounding would otherwise pass back and forth
    between two parts for ever. [] where no such moves exist."""
    cost = np.asarray(cost, dtype=float)
    load = np.array([cost[p].sum() for p in parts])
    if len(parts) < 2 or load.max() <= 0:
        return []
    held = [np.sort(np.asarray(p, dtype=np.int64)) for p in parts]
    moves, moved, before, fair = [], [], load.max(), (1 + REBALANCE_GAIN) * load.mean()
    while True:
        hi, lo = int(np.argmax(load)), int(np.argmin(load))
        if load[hi] <= fair:  # balanced enough: a move more costs a transfer and gains little
            break
        gap = load[hi] - load[lo]
        c = cost[held[hi]]
        fits = np.flatnonzero((c > 0) & (c < gap) & ~np.isin(held[hi], moved))
        if not fits.size:
            break
        k = fits[np.argmin(np.abs(c[fits] - gap / 2))]  # the first of equals: the lowest index
        i = int(held[hi][k])
        held[hi] = np.delete(held[hi], k)
        held[lo] = np.insert(held[lo], np.searchsorted(held[lo], i), i)
        load[hi] -= cost[i]
        load[lo] += cost[i]
        moves.append((i, hi, lo))
        moved.append(i)
    return moves if load.max() < (1 - REBALANCE_GAIN) * before else []


def group_alive(pgid):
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
        while time.monotonic() < deadline and group_alive(p.pid):
            time.sleep(0.01)


def _shutdown(chans):
    """Ask every connected worker to stop, then collect their answers and close the channels."""
    live = [c for c in chans if c is not None]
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


def _accept(lsock, secret, chans, left):
    """One connection that proves the secret and names a free worker id: (id, channel), or None
    (nothing came within a second, or a peer that was refused and logged)."""
    lsock.settimeout(min(left, 1.0))
    try:
        sock, _ = lsock.accept()
    except socket.timeout:
        return None
    # a peer that connects and says nothing holds the accept loop this long at most
    sock.settimeout(min(HANDSHAKE_TIMEOUT, max(left, 0.1)))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    chan = protocol.Channel(sock)
    try:
        wid = protocol.driver_handshake(chan, secret)
        w = int(wid)
        if not 0 <= w < len(chans) or chans[w] is not None:
            raise protocol.ProtocolError(f"unexpected worker id {wid!r}")
    except (protocol.ProtocolError, ValueError, OSError) as exc:
        log.warning("refused a connection: %s", exc)
        chan.close()
        return None
    sock.settimeout(None)
    return w, chan


class WorkerGroup:
    """n_workers worker processes holding the parts of n_items (dealt round-robin until
    set_parts deals anew), on this host or, with remote (multiscale.mpi.Ranks), on MPI ranks too.
    reply_timeout: seconds a worker may take to answer (0: automatic)."""

    def __init__(self, n_items, n_workers, reply_timeout=0.0, host="127.0.0.1", start_timeout=120.0, python=None,
                 remote=None):
        self.n_workers, self.remote = int(n_workers), remote
        self.reply_timeout, self._slowest = float(reply_timeout), 0.0
        self.set_parts(deal(n_items, self.n_workers))
        self.secret = protocol.new_secret()
        self.procs, self.chans, self.pids = [], [], []
        self.address = None
        self._rid = 0
        self._closed = False
        self._launch = (host, start_timeout, python or sys.executable)  # what restart starts again

    def set_parts(self, parts):
        """Deal the items anew (the workers that hold them must be started afterwards)."""
        self.parts = parts
        self._order = np.concatenate(parts)  # item of each gathered row
        self._where = {int(i): (w, j) for w, p in enumerate(parts) for j, i in enumerate(p)}

    def where(self, item):
        """(worker, index among the worker's items) of an item."""
        return self._where[int(item)]

    def start(self):
        """Start the workers and wait until each has connected and proved the secret."""
        host, timeout, python = self._launch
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
                self._check_started(left, timeout)
                accepted = _accept(lsock, self.secret, self.chans, left)
                if accepted is not None:
                    self.chans[accepted[0]] = accepted[1]
        finally:
            lsock.close()

    def _check_started(self, left, timeout):
        """A WorkerError if a worker exited before connecting, or the time to connect is up."""
        for w, p in enumerate(self.procs):
            if self.chans[w] is None and p is not None and p.poll() is not None:
                raise WorkerError(f"RVE worker {w} exited with code {p.returncode} before connecting")
        if left <= 0:
            missing = [w for w, c in enumerate(self.chans) if c is None]
            raise WorkerError(f"RVE workers {', '.join(self._named(w) for w in missing[:3])}"
                              f"{' ...' if len(missing) > 3 else ''} did not connect within {timeout:.0f} s")

    def _named(self, w):
        return f"{w} ({self.remote.where(w)})" if self.remote else str(w)

    def describe(self, w):
        p = self.parts[w].tolist()
        rves = ", ".join(map(str, p)) if len(p) <= 4 else f"{p[0]}, {p[1]}, ..., {p[-1]}"
        where = f"{self.remote.where(w)}, " if self.remote else ""
        return f"RVE worker {w} ({where}pid {self.pids[w]}, RVEs {rves})"

    def gather(self, reply):
        """Every array of the workers' replies, in item order."""
        out = {}
        for k in reply[0][1]:
            rows = np.concatenate([r[1][k] for r in reply])
            out[k] = np.empty_like(rows)
            out[k][self._order] = rows
        return out

    def broadcast(self, op):
        """The same request without arguments to every worker; their replies."""
        return self.scatter(op, [({}, None)] * self.n_workers)

    def scatter(self, op, requests):
        """Send one request per worker, then gather all replies (workers compute meanwhile)."""
        if self._closed:
            raise WorkerError("the RVE pool is closed")
        self._rid += 1
        for w, (head, arrays) in enumerate(requests):
            h = dict(head, op=op, id=self._rid)
            try:
                self.chans[w].send(h, arrays)
            except OSError as exc:
                raise WorkerError(f"{self.describe(w)} is gone ({exc}) during '{op}'") from None
        limit = self.reply_timeout or max(TIMEOUT_FLOOR, TIMEOUT_FACTOR * self._slowest,
                                          len(self.parts[0]) if op == "load" else 0.0)  # ~1 s per packing
        t0 = time.monotonic()
        replies, errors = self._collect(op, len(requests), limit, t0)
        if errors:
            lines = [f"{self.describe(w)}: {e}" for w, e in sorted(errors.items())]
            raise WorkerError(f"'{op}' failed: " + "; ".join(lines), [e for _, e in sorted(errors.items())])
        self._slowest = max(self._slowest, time.monotonic() - t0)
        return replies

    def _collect(self, op, n, limit, t0):
        """The n workers' replies to op within limit seconds of t0, and their error messages."""
        replies, errors = [None] * n, {}
        # replies are read as they come, so that reading one overlaps the others' computing
        # (with many workers the driver's time per message adds up)
        with selectors.DefaultSelector() as sel:
            for w in range(n):
                sel.register(self.chans[w].sock, selectors.EVENT_READ, w)
            while sel.get_map():
                left = limit - (time.monotonic() - t0)
                ready = sel.select(timeout=left) if left > 0 else []
                if not ready:
                    w = min(k.data for k in sel.get_map().values())
                    raise WorkerError(f"{self.describe(w)} did not answer '{op}' within {limit:.0f} s (hung or "
                                      f"stopped; material.reply_timeout)")
                for key, _ in ready:
                    w = key.data
                    sel.unregister(key.fileobj)
                    replies[w] = self._reply(w, op, left)
                    if replies[w][0].get("op") == "error":
                        errors[w] = str(replies[w][0].get("error"))
        return replies, errors

    def _reply(self, w, op, left):
        """Worker w's answer to request op, whose frame has begun (the selector said so)."""
        sock = self.chans[w].sock
        try:  # the rest follows at once, unless the worker died in the middle of it
            sock.settimeout(max(left, 1.0))
            h, arrays = self.chans[w].recv()
        except socket.timeout:
            raise WorkerError(f"{self.describe(w)} stopped in the middle of its answer to '{op}'") from None
        except (protocol.ProtocolError, OSError) as exc:
            raise WorkerError(f"{self.describe(w)} died during '{op}': {exc}") from None
        finally:
            sock.settimeout(None)
        self.pids[w] = h.get("pid", self.pids[w])
        if h.get("op") != "error" and h.get("id") != self._rid:
            raise WorkerError(f"{self.describe(w)} answered request {h.get('id')} instead of {self._rid}")
        return h, arrays

    def reap(self):
        """After a commit: the first generation of workers exits at its first one; reap it."""
        for p in self.procs:
            if p is not None and p.returncode is None:
                try:  # it has handed over and is leaving (its child answered): a moment at most
                    p.wait(timeout=1.0)
                except subprocess.TimeoutExpired:
                    pass

    def restart(self):
        """Stop every worker and start new ones (for the parts as they are dealt now)."""
        self.stop()
        self.start()

    def stop(self):
        """A polite shutdown of every worker, then their process groups are killed."""
        _shutdown(self.chans)
        kill_groups(self.procs)
        if self.remote:
            self.remote.stop()

    def close(self):
        """Stop every worker for good: a later request is a WorkerError."""
        if self._closed:
            return
        self._closed = True
        self.stop()
