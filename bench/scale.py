"""Scale figures (make bench-scale): what a batch and a load step cost against the worker count,
what the transport costs per message, and a model of a step at 64 to 8192 RVEs on 2 to 1000
workers fitted to those measurements.

  python -m bench.scale [--skip-runs] [--skip-transport] [--out DIR]

Writes DIR (default docs/scaling)/{transport,runs,fem,balance,model}.csv and efficiency.png:
- transport: the driver's time per batch (one request to every worker, every reply back) with
  workers that answer at once, over the run's socket protocol (HMAC'd frames) and over MPI
  (mpi4py buffers), for W = 1, 2, 4, 8 processes on this machine (oversubscribed past 2 cores);
- runs: the smooth biaxial case, reduced (2 x 4 elements, 32 RVEs) and paper size (8 x 16, 512
  RVEs), a few steps under `mpirun -n W`, W = 1, 2, 4, 8: wall time per batch and per step,
  orchestration overhead 1 - DEM time / (W * wall);
- fem: the FEM's time per Newton iteration against Gauss points (linear-elastic runs);
- balance: the workers' idle fraction over the paper-size smooth run (make paper's, from its own
  per-RVE DEM steps: docs/scaling/smooth_dem_steps.csv with docs/paper/smooth-constant, or
  runs/biaxial-smooth when its gauss.h5 is here), round-robin and with the pool's rebalancing at checkpoints;
- model: a load step = iterations x (slowest worker's busy time + orchestration(W) + FEM(R)),
  each RVE's cost following one measured RVE of that run, for both deals, a bound (each step dealt
  by its own cost, no driver, no FEM), a relay per host (not built) and RVEs ten times dearer.
"""
import argparse
import csv
import json
import math
import os
import socket
import subprocess
import sys
import time

import numpy as np

from multiscale.mpi import launcher_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join("docs", "scaling")
WORKERS = (1, 2, 4, 8)
RVES_PER_MESSAGE = 8  # a request and a reply the size of 8 RVEs' (the 3D target: 8192 on 1000)
ROUNDS = 300
CASES = {"reduced": ["problem.nx=2", "problem.ny=4", "loading.target=0.005"],
         "paper": ["loading.target=0.003"]}
# runs.csv was made on an earlier case file; the settings that the case file and the defaults have
# changed since are spelled out so that the runs can be made again: k = 1e5 and no accept_stalled, the
# quasi-static check at 0.05, the constant strain rate and material.rebalance on (with no checkpoint in
# these runs it never acted)
PINNED = ["material.dem_steps_per_strain=1e5", "material.strain_rate=constant", "material.max_unbalanced=0.05",
          "newton.accept_stalled=false", "material.rebalance=true"]


def _reply_arrays(n):
    """What a worker sends back per trial for n RVEs (multiscale.rve.RveMaterial.trial reads these)."""
    return {"stress": np.zeros((n, 3)), "tangent": np.zeros((n, 3, 3)), "dem_steps": np.zeros(n, dtype=np.int64),
            "unbalanced": np.zeros(n), "contacts": np.zeros(n, dtype=np.int64)}


def echo(address, worker):
    """A stand-in worker that answers every request at once (python -m bench.scale echo ...)."""
    from multiscale import protocol
    chan = protocol.Channel(protocol.connect(address))
    protocol.worker_handshake(chan, protocol.secret_from_env(), worker)
    arrays = _reply_arrays(RVES_PER_MESSAGE)
    while True:
        h, _ = chan.recv()
        if h.get("op") == "shutdown":
            return 0
        chan.send({"op": "trial", "id": h["id"], "dem_seconds": 0.0, "trial_seconds": 0.0}, arrays)


def socket_batch(n_workers, rounds=ROUNDS):
    """Seconds per batch over the socket protocol, the pool's way (send all, then receive all)."""
    from multiscale import protocol
    secret = protocol.new_secret()
    lsock = socket.socket()
    lsock.bind(("127.0.0.1", 0))
    lsock.listen(n_workers)
    address = "%s:%d" % lsock.getsockname()
    env = dict(os.environ, **{protocol.SECRET_ENV: secret})
    procs = [subprocess.Popen([sys.executable, "-m", "bench.scale", "echo", address, str(w)], cwd=ROOT, env=env)
             for w in range(n_workers)]
    chans = []
    for _ in procs:
        sock, _ = lsock.accept()
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        chans.append(protocol.Channel(sock))
        protocol.driver_handshake(chans[-1], secret)
    lsock.close()
    request = {"dstrain": np.zeros((RVES_PER_MESSAGE, 3))}
    times, cpu0 = [], time.process_time()
    for r in range(rounds):
        t0 = time.perf_counter()
        for c in chans:
            c.send({"op": "trial", "id": r, "continue": True}, request)
        for c in chans:
            c.recv()
        times.append(time.perf_counter() - t0)
    cpu = (time.process_time() - cpu0) / rounds / n_workers
    for c in chans:
        c.send({"op": "shutdown", "id": -1})
    for p in procs:
        p.wait()
    return float(np.median(times)), cpu


def mpi_echo(rounds=ROUNDS):
    """The same batch over MPI buffers (python -m bench.scale mpi-echo under mpirun)."""
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    n = RVES_PER_MESSAGE
    req, rep = np.zeros(3 * n), np.zeros(15 * n)  # dstrain; stress, tangent, three diagnostics
    times, cpu = [], 0.0
    for _ in range(rounds):
        comm.Barrier()
        c0 = time.process_time()
        t0 = time.perf_counter()
        if comm.rank == 0:
            for r in range(1, comm.size):
                comm.Send(req, dest=r)
            for r in range(1, comm.size):
                comm.Recv(rep, source=r)
            times.append(time.perf_counter() - t0)
            cpu += time.process_time() - c0
        else:
            comm.Recv(req, source=0)
            comm.Send(rep, dest=0)
    if comm.rank == 0:
        print(json.dumps({"seconds": float(np.median(times)), "cpu": cpu / rounds / (comm.size - 1)}))


def mpi_batch(n_workers):
    r = subprocess.run(["mpirun", "-n", str(n_workers + 1), "--oversubscribe", "--mca", "mpi_yield_when_idle", "1",
                        sys.executable, "-m", "bench.scale", "mpi-echo"], cwd=ROOT, env=launcher_env(),
                       capture_output=True, text=True, check=True)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    return out["seconds"], out["cpu"]


def transport():
    rows = []
    for w in WORKERS:
        (s, s_cpu), (m, m_cpu) = socket_batch(w), mpi_batch(w)
        # the driver's processor time per request and reply is what grows with the worker count
        rows.append({"workers": w, "socket_batch_ms": round(1e3 * s, 3), "mpi_batch_ms": round(1e3 * m, 3),
                     "socket_driver_us_per_message": round(1e6 * s_cpu, 1),
                     "mpi_driver_us_per_message": round(1e6 * m_cpu, 1)})
        print("transport", rows[-1], flush=True)
    return rows


def run_case(name, n_workers):
    out = os.path.join("runs", "scale", f"{name}-w{n_workers}")
    subprocess.run(["rm", "-rf", out], check=True, cwd=ROOT)
    cmd = ["mpirun", "-n", str(n_workers), "--oversubscribe", sys.executable, "-m", "multiscale", "run",
           "cases/biaxial_smooth.toml", "--out", out, "--set", "output.fields_every=0",
           "--set", "output.checkpoint_every=0"]
    for o in PINNED + CASES[name]:
        cmd += ["--set", o]
    subprocess.run(cmd, cwd=ROOT, env=launcher_env(), check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(ROOT, out, "run_summary.json")) as f:
        seg = json.load(f)["segments"][-1]
    with open(os.path.join(ROOT, out, "platen.csv")) as f:
        steps = list(csv.DictReader(f))
    step_s = [float(r["wall_time_s"]) for r in steps]
    wall = seg["wall_seconds"]
    return {"case": name, "rves": 32 if name == "reduced" else 512, "workers": n_workers, "steps": len(steps),
            "batches": seg["trials"], "batch_s": round(wall / seg["trials"], 4),
            "step_s": round(float(np.mean(step_s)), 3),
            "dem_s_per_batch_per_worker": round(seg["dem_seconds"] / seg["trials"] / n_workers, 4),
            "orchestration_s_per_batch": round((wall - seg["trial_seconds_max"]) / seg["trials"], 5),
            "overhead": round(1 - seg["dem_seconds"] / (n_workers * wall), 4),
            "load_balance": round(seg["load_balance"], 4), "fem_and_rest_s_per_step":
            round((sum(step_s) - wall - seg["commit_seconds"]) / len(steps), 3)}


def runs():
    rows = []
    for name in CASES:
        for w in WORKERS:
            rows.append(run_case(name, w))
            print("run", rows[-1], flush=True)
    return rows


def fem_cost(sizes=((8, 16), (16, 32), (32, 64))):
    """Seconds of the FEM (assembly, solve, the rest; rank 0's serial share) per Newton iteration
    against Gauss points: the biaxial mesh with the linear-elastic material, whose evaluation
    costs next to nothing."""
    rows = []
    for nx, ny in sizes:
        out = os.path.join("runs", "scale", f"fem-{nx}x{ny}")
        subprocess.run(["rm", "-rf", out], check=True, cwd=ROOT)
        subprocess.run([sys.executable, "-m", "multiscale", "run", "cases/tiny_elastic.toml", "--out", out,
                        "--set", f"problem.nx={nx}", "--set", f"problem.ny={ny}", "--set", "output.fields_every=0",
                        "--set", "output.gauss_every=0", "--set", "output.checkpoint_every=0"],
                       cwd=ROOT, check=True, capture_output=True)
        with open(os.path.join(ROOT, out, "platen.csv")) as f:
            steps = list(csv.DictReader(f))[1:]  # the first step also compiles the forms
        per_iteration = sum(float(r["wall_time_s"]) for r in steps) / sum(int(r["newton_iterations"]) for r in steps)
        rows.append({"cells": nx * ny, "gauss_points": 4 * nx * ny, "fem_s_per_iteration": round(per_iteration, 5)})
        print("fem", rows[-1], flush=True)
    return rows


# --- the model ---
# make paper's smooth run at the constant strain rate, whose RVEs' DEM steps DEM_STEPS holds and
# whose costs the committed balance.csv and model.csv are: platen.csv, run_summary.json (docs/paper/smooth
# is a later run)
PAPER_RUN = os.path.join("docs", "paper", "smooth-constant")
DEM_STEPS = os.path.join("docs", "scaling", "smooth_dem_steps.csv")  # its RVEs' DEM steps, a row a step


def dem_steps_per_rve(run=os.path.join("runs", "biaxial-smooth"), keep=True):
    """Each RVE's DEM steps in each step of the paper-size smooth run (steps x RVEs), and the folder
    of that run's platen.csv and run_summary.json: the run's gauss.h5 and its folder when it is here
    (the steps then written to DEM_STEPS unless not keep), else DEM_STEPS and PAPER_RUN."""
    h5 = os.path.join(ROOT, run, "gauss.h5")
    if os.path.isfile(h5):
        import h5py
        with h5py.File(h5) as g:
            steps = np.array([g[k]["dem_steps"][()] for k in sorted(g)], dtype=np.int64)
        if keep:
            np.savetxt(os.path.join(ROOT, DEM_STEPS), steps, fmt="%d", delimiter=",")
        return steps.astype(float), run
    if not keep:
        raise FileNotFoundError(f"{h5}: the run's per-RVE DEM steps are not here")
    return np.loadtxt(os.path.join(ROOT, DEM_STEPS), delimiter=",", ndmin=2), PAPER_RUN


def measured_costs(run=None):
    """From the paper-size smooth run (or another run folder with its gauss.h5: an adaptive one, whose
    inactive points take no DEM steps): each RVE's DEM steps per Newton trial in each step (its step
    total over the step's iterations), the iterations of each step, the seconds of one DEM step of
    one RVE, and a worker's busy time over its DEM time (the rest of a trial: strain, stress, tangent)."""
    steps, run = dem_steps_per_rve() if run is None else dem_steps_per_rve(run, keep=False)
    with open(os.path.join(ROOT, run, "platen.csv")) as f:
        iters = np.array([int(r["newton_iterations"]) for r in csv.DictReader(f)])[:len(steps)]
    with open(os.path.join(ROOT, run, "run_summary.json")) as f:
        seg = json.load(f)["segments"][-1]
    return (steps / np.maximum(iters, 1)[:, None], iters, seg["dem_seconds"] / steps.sum(),
            seg["trial_seconds"] / seg["dem_seconds"])


def dealt_over_run(cost, n_workers, every=10, per_step=False):
    """Each step's worker shares of the cost (steps x workers) under the round-robin deal and
    under the pool's rebalancing (multiscale.rve: at every checkpoint, by that step's cost); with
    per_step also "moved": the fewest packings moved after every step by its cost (the similarity
    material's rule with material.rebalance, multiscale.adaptive)."""
    from multiscale.workers import better_deal, deal, fewest_moves
    static = deal(cost.shape[1], n_workers)
    parts, out = static, {"static": [], "balanced": []}
    held = [set(p.tolist()) for p in static]  # the deal after the moves so far
    if per_step:
        out["moved"] = []
    for s, c in enumerate(cost):
        out["static"].append([c[p].sum() for p in static])
        out["balanced"].append([c[p].sum() for p in parts])
        if (s + 1) % every == 0:  # a checkpoint after step s + 1: the pool's rule
            parts = better_deal(c, parts) or parts
        if per_step:
            out["moved"].append([c[list(h)].sum() for h in held])
            for i, a, b in fewest_moves(c, [np.array(sorted(h)) for h in held]):
                held[a].remove(i)
                held[b].add(i)
    return {k: np.array(v) for k, v in out.items()}


def efficiency(costs, rves, workers, fit, fem, per_message=1, dearer=1.0, seed=1, per_step=False):
    """Modelled step time and efficiency (DEM time / (workers x wall), as measured in runs.csv)
    of a load step, averaged over the paper run's steps, for the round-robin deal ("static") and
    the pool's rebalancing at checkpoints ("balanced"). per_message: workers behind one driver
    message (a host relay: not built); dearer: every RVE's DEM time times this; per_step: also
    "moved", the packings moved after every step by its cost."""
    per_trial, iters, t_dem, busy = costs
    rng = np.random.default_rng(seed)
    # each model RVE follows one measured RVE; a random order: where the deal puts the band's
    c = per_trial[:, rng.integers(per_trial.shape[1], size=rves)] * t_dem * dearer
    o = fit[0] + fit[1] * math.ceil(workers / per_message)
    dem = (iters * c.sum(axis=1)).sum()
    out = {}
    for kind, shares in dealt_over_run(c, workers, per_step=per_step).items():
        wall = (iters * (busy * shares.max(axis=1) + o + fem(rves))).sum()
        out[kind] = (wall / len(iters), dem / (workers * wall))
    # the bound: each step dealt by its own cost (known beforehand), no driver, no FEM
    from multiscale.workers import deal_by_cost
    wall = sum(i * max(x[p].sum() for p in deal_by_cost(x, workers)) for i, x in zip(iters, c))
    out["bound"] = (wall / len(iters), dem / (workers * wall))
    # what holds the bound down: a worker's fair share of a step is less than one RVE's cost
    out["active_per_worker"] = float((c > 0).sum(axis=1).mean() / workers)
    out["steps_one_rve_over_share"] = int((c.max(axis=1) > c.sum(axis=1) / workers).sum())
    return out, iters.sum() * o / (out["balanced"][0] * len(iters))


def idle(workers=(2, 8, 16, 64, 128)):
    """The idle fraction of the workers over the paper run (1 - mean share / largest share of each
    step's DEM steps, weighted by the step's DEM steps), before and after rebalancing: the DEM
    steps are the run's own, and a deal does not change them."""
    cost, run = dem_steps_per_rve()
    with open(os.path.join(ROOT, run, "platen.csv")) as f:
        peak = int(np.argmax([-float(r["platen_stress"]) for r in csv.DictReader(f)]))
    rows = []
    for w in workers:
        d = dealt_over_run(cost, w)
        row = {"workers": w}
        for kind, shares in d.items():
            for part, sl in (("", slice(None)), ("_pre_peak", slice(0, peak + 1)), ("_post_peak", slice(peak + 1, None))):
                x = shares[sl]
                row[f"idle_{kind}{part}"] = round(1 - x.sum() / (w * x.max(axis=1).sum()), 3)
        rows.append(row)
        print("idle", row, flush=True)
    return rows


PAIRS = ((64, 16), (512, 2), (512, 16), (512, 80), (8192, 16), (8192, 80), (8192, 1000))
PER_HOST = 16  # workers a host relay would stand for (a design: docs/scaling.md)
DEARER = 10.0  # an RVE this many times dearer than the 400-disk one (a 3D packing: not measured)


def model(fit, fem, costs=None):
    """The model's rows; with costs (another run's: --costs-of) also the packings moved each step."""
    moved = costs is not None
    costs = costs or measured_costs()
    rows = []
    for rves, workers in PAIRS:
        e, share = efficiency(costs, rves, workers, fit, fem, per_step=moved)
        relay, _ = efficiency(costs, rves, workers, fit, fem, per_message=PER_HOST)
        dear, _ = efficiency(costs, rves, workers, fit, fem, dearer=DEARER)
        rows.append({"rves": rves, "workers": workers, "rves_per_worker": round(rves / workers, 2),
                     "step_s_static": round(e["static"][0], 3), "step_s_balanced": round(e["balanced"][0], 3),
                     "efficiency_static": round(e["static"][1], 3), "efficiency_balanced": round(e["balanced"][1], 3),
                     "efficiency_bound": round(e["bound"][1], 3),
                     "orchestration_share_balanced": round(share, 3),
                     "efficiency_balanced_host_relay": round(relay["balanced"][1], 3),
                     f"efficiency_balanced_rve_x{DEARER:g}": round(dear["balanced"][1], 3)})
        if moved:
            rows[-1].update(step_s_moved=round(e["moved"][0], 3), efficiency_moved=round(e["moved"][1], 3),
                            active_rves_per_worker=round(e["active_per_worker"], 2),
                            steps_one_rve_over_fair_share=e["steps_one_rve_over_share"])
        print("model", rows[-1], flush=True)
    return rows


def plot(fit, fem):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    costs = measured_costs()
    ws = np.unique(np.geomspace(2, 2048, 20).astype(int))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for rves, style in ((512, ":"), (8192, "-")):
        for kind, per, colour, label in (("static", 1, "C0", "round-robin"), ("balanced", 1, "C1", "rebalanced"),
                                         ("balanced", PER_HOST, "C2", f"rebalanced, a relay per {PER_HOST} workers")):
            eff = [efficiency(costs, rves, w, fit, fem, per_message=per)[0][kind][1] for w in ws if w <= rves]
            ax.semilogx(ws[:len(eff)], eff, style, color=colour, label=f"{rves} RVEs, {label}")
    bound = [efficiency(costs, 8192, w, fit, fem)[0]["bound"][1] for w in ws]
    ax.semilogx(ws, bound, "--", color="grey", label="8192 RVEs, bound: each step dealt by its own cost, no driver, no FEM")
    ax.axhline(0.8, color="grey", lw=0.5)
    ax.set_xlabel("RVE workers")
    ax.set_ylabel("efficiency of a load step (model)")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(ROOT, OUT, "efficiency.png"), dpi=120)


def write(name, rows):
    os.makedirs(os.path.join(ROOT, OUT), exist_ok=True)
    with open(os.path.join(ROOT, OUT, name), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def read(name):
    with open(os.path.join(ROOT, OUT, name), newline="") as f:
        return list(csv.DictReader(f))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", nargs="*", help=argparse.SUPPRESS)
    ap.add_argument("--skip-runs", action="store_true", help="model from the committed runs.csv")
    ap.add_argument("--skip-transport", action="store_true", help="use the committed transport.csv")
    ap.add_argument("--out", default=os.path.join("docs", "scaling"), help="folder of the CSV files and the plot")
    ap.add_argument("--costs-of", metavar="RUN", help="model only, with the per-RVE DEM steps of this paper-size run "
                    "folder (e.g. an adaptive one, runs/adaptivity-rough-3e-3): writes model_<its name>.csv")
    a = ap.parse_args(argv)
    if a.costs_of:  # the measured transport and runs stand
        a.skip_runs = a.skip_transport = True
    global OUT
    OUT = a.out
    if a.what[:1] == ["echo"]:
        return echo(a.what[1], a.what[2])
    if a.what[:1] == ["mpi-echo"]:
        return mpi_echo()
    if not a.skip_transport:
        write("transport.csv", transport())
    if not a.skip_runs:
        write("runs.csv", runs())
        write("fem.csv", fem_cost())
    # orchestration per batch = a + b W: b the driver's processor time per request and reply
    # (transport, the most workers measured: oversubscribed runs would charge the driver for the
    # workers' time slices), a what is left of the single-worker paper-size run's
    b = float(read("transport.csv")[-1]["socket_driver_us_per_message"]) * 1e-6
    paper = {int(r["workers"]): r for r in read("runs.csv") if r["case"] == "paper"}
    fit = (max(float(paper[1]["orchestration_s_per_batch"]) - b, 0.0), b)
    # the FEM's time per iteration grows like a power of the Gauss points: fitted to fem.csv
    f = read("fem.csv")
    slope, icpt = np.polyfit(np.log([float(r["gauss_points"]) for r in f]),
                             np.log([float(r["fem_s_per_iteration"]) for r in f]), 1)
    fem = lambda points: math.exp(icpt) * points ** slope  # noqa: E731
    print(f"orchestration per batch = {fit[0] * 1e3:.2f} ms + {fit[1] * 1e6:.1f} us x workers; FEM per iteration "
          f"{fem(512) * 1e3:.1f} ms at 512 Gauss points, {fem(8192) * 1e3:.1f} ms at 8192 (exponent {slope:.2f})")
    if a.costs_of:
        write(f"model_{os.path.basename(os.path.normpath(a.costs_of))}.csv", model(fit, fem, measured_costs(a.costs_of)))
        return 0
    write("balance.csv", idle())
    write("model.csv", model(fit, fem))
    plot(fit, fem)
    return 0


if __name__ == "__main__":
    sys.exit(main())
