"""The 3D RVE (make rve3d-study): the sphere-count study, the triaxial element test at a second
pressure, and a 3D RVE's cost per DEM step beside a 2D one's -> docs/rve3d/ (docs/rve3d.md).

1. Sizes: for each sphere count and seed, the 3D recipe's packing (yade_scripts.prepare_rve,
   dim = 3, consolidated to 100 kPa) and its drained triaxial test to 10 % at 100 kPa
   (yade_scripts.triaxial_test). The chosen size is the smallest whose seeds' mean peak and
   end-of-test friction angles both lie within the range of the largest size's seeds.
2. Pressure: the chosen size, seed 1, consolidated to and tested at --pressure.
3. Cost: seconds per DEM step of a 2D packing and of a 3D one, alternated in one process.
Packings and raw tests go to runs/rve3d/ (kept: a rerun does only what is missing); each job
is a process of its own, --jobs at a time.

    python -m bench.rve3d --sizes 500 1000 2000 --seeds 3 --jobs 2
"""
import argparse
import concurrent.futures
import csv
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time

import numpy as np

OUT = "docs/rve3d"
WORK = "runs/rve3d"
FIELDS = ["particles", "seed", "pressure", "void_ratio_0", "coordination_0", "dt", "consolidation_steps",
          "prepare_seconds", "phi_peak_deg", "axial_strain_at_peak", "phi_cs_deg", "psi_max_deg", "psi_end_deg",
          "volumetric_strain_at_end", "dem_steps", "test_seconds"]


def packing_path(n, seed, pressure):
    """Where the packing of n spheres of this seed, consolidated to this pressure, is kept."""
    tag = "" if pressure == 1e5 else f"_p{pressure / 1e3:g}kPa"
    return os.path.join(WORK, f"rve3d_{n}_s{seed}{tag}.yade.bin")


def job(n, seed, pressure, target=0.1):
    """Prepare one packing (if missing) and run its triaxial test at its own pressure (if
    missing); returns the row of FIELDS."""
    packing = packing_path(n, seed, pressure)
    test_dir = packing.replace(".yade.bin", "_triaxial")
    py = [sys.executable, "-m"]
    failed = packing + ".failed"  # a recipe that did not consolidate: recorded, not retried
    if os.path.exists(failed):
        return {"particles": n, "seed": seed, "pressure": pressure, "failed": open(failed).read().strip()}
    if not os.path.exists(packing + ".json"):
        r = subprocess.run(py + ["yade_scripts.prepare_rve", "--dim", "3", "--particles", str(n), "--seed", str(seed),
                                 "--pressure", repr(pressure), "--out", packing], stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            with open(failed, "w") as f:
                f.write(r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit {r.returncode}")
            return job(n, seed, pressure, target)
    if not os.path.exists(os.path.join(test_dir, "triaxial_test.json")):
        subprocess.run(py + ["yade_scripts.triaxial_test", "--packing", packing, "--out", test_dir,
                             "--confining", repr(pressure), "--target", repr(target)], check=True, stdout=subprocess.DEVNULL)
    meta = json.load(open(packing + ".json"))
    test = json.load(open(os.path.join(test_dir, "triaxial_test.json")))
    os.makedirs(os.path.join(OUT, "curves"), exist_ok=True)
    shutil.copy(os.path.join(test_dir, "triaxial_test.csv"), os.path.join(OUT, "curves", os.path.basename(test_dir) + ".csv"))
    return {"particles": n, "seed": seed, "pressure": pressure, "void_ratio_0": meta["void_ratio"],
            "coordination_0": meta["coordination"], "dt": meta["dt"],
            "consolidation_steps": meta["consolidation_steps"], "prepare_seconds": meta["seconds"],
            **{k: test[k] for k in FIELDS[8:-2]}, "dem_steps": test["dem_steps"], "test_seconds": test["seconds"]}


def run_jobs(specs, jobs, target):
    with concurrent.futures.ProcessPoolExecutor(jobs) as pool:
        return list(pool.map(job, *zip(*specs), [target] * len(specs)))


def choose_size(rows):
    """The smallest size whose mean phi_peak and phi_cs lie within the largest size's range of seeds."""
    sizes = sorted({r["particles"] for r in rows})
    by = {n: [r for r in rows if r["particles"] == n] for n in sizes}
    band = {k: (min(r[k] for r in by[sizes[-1]]), max(r[k] for r in by[sizes[-1]])) for k in ("phi_peak_deg", "phi_cs_deg")}
    stats = {}
    for n in sizes:
        stats[n] = {k: {"mean": statistics.mean(r[k] for r in by[n]),
                        "spread": max(r[k] for r in by[n]) - min(r[k] for r in by[n])}
                    for k in ("phi_peak_deg", "phi_cs_deg", "axial_strain_at_peak", "psi_max_deg", "void_ratio_0",
                              "coordination_0")}
        stats[n]["seeds"] = len(by[n])
    chosen = next(n for n in sizes if all(band[k][0] <= stats[n][k]["mean"] <= band[k][1] for k in band))
    return chosen, band, stats


def cost_per_step(packing_2d, packing_3d, steps, repeats):
    """Seconds per DEM step of both packings, alternated, in a process of their own: CPU seconds of
    that process (other runs share the cores, which wall time would count) and wall seconds."""
    code = f"""
import json, time, numpy as np
from yade_scripts import dem, dem3d
out = {{"2d": [], "3d": [], "2d_wall": [], "3d_wall": []}}
for _ in range({repeats}):
    for key, kern, path, de in (("2d", dem, {packing_2d!r}, [0.0, -1e-3, 0.0]),
                                ("3d", dem3d, {packing_3d!r}, [0.0, -1e-3, 0.0, 0.0, 0.0, 0.0])):
        dem.O.load(path)
        dem.run_steps(20)  # the collider's first sort and the first contacts, outside the timing
        t, c = time.perf_counter(), time.process_time()
        kern.apply_strain(np.array(de), {steps} * 1e3, 2)
        out[key].append((time.process_time() - c) / ({steps} + 1))
        out[key + "_wall"].append((time.perf_counter() - t) / ({steps} + 1))
print(json.dumps(out))
"""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    t0 = time.time()
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    per = json.loads(r.stdout.strip().splitlines()[-1])
    med = {k: statistics.median(v) for k, v in per.items()}
    return {"packing_2d": packing_2d, "packing_3d": packing_3d, "steps_per_repeat": steps + 1, "repeats": repeats,
            "seconds_per_step_2d": med["2d"], "seconds_per_step_3d": med["3d"], "ratio_3d_2d": med["3d"] / med["2d"],
            "wall_per_step_2d": statistics.median(per["2d_wall"]), "wall_per_step_3d": statistics.median(per["3d_wall"]),
            "all_2d": per["2d"], "all_3d": per["3d"], "wall_seconds": time.time() - t0,
            "load_average_before": os.getloadavg()[0], "cores": os.cpu_count(), "python": platform.python_version()}


def reference_2d(folder="docs/rve-biaxial"):
    """The 2D element test's measures as the triaxial test takes them (its curve, its packing's
    metadata): phi from sigma_1 and sigma_3, phi_cs over the same last CRITICAL_WINDOW."""
    from yade_scripts.triaxial_test import CRITICAL_WINDOW
    a = np.loadtxt(os.path.join(folder, "element_test.csv"), delimiter=",", skiprows=1)
    phi = np.degrees(np.arcsin((a[:, 2] - a[:, 1]) / (-a[:, 1] - a[:, 2])))
    meta = json.load(open(os.path.join(folder, "rve_400_metadata.json")))
    test = json.load(open(os.path.join(folder, "element_test.json")))
    return {"source": folder, "particles": meta["parameters"]["particles"], "void_ratio_0": meta["void_ratio"],
            "coordination_0": meta["coordination"], "dt": meta["dt"], "phi_peak_deg": float(phi.max()),
            "axial_strain_at_peak": float(a[np.argmax(phi), 0]),
            "phi_cs_deg": float(phi[a[:, 0] >= a[-1, 0] - CRITICAL_WINDOW - 1e-12].mean()),
            "psi_max_deg": test["max_dilatancy_angle_deg"]}


def figure(rows, chosen, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from yade_scripts.triaxial_test import mobilised_friction_deg
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    colors = {n: c for n, c in zip(sorted({r["particles"] for r in rows}), ("tab:blue", "tab:orange", "tab:green", "tab:red"))}
    for r in rows:
        name = os.path.basename(packing_path(r["particles"], r["seed"], r["pressure"])).replace(".yade.bin", "_triaxial")
        c = np.loadtxt(os.path.join(OUT, "curves", name + ".csv"), delimiter=",", skiprows=1)
        other = r["pressure"] != 1e5
        label = (f"{r['particles']} spheres, {r['pressure'] / 1e3:g} kPa" if other else
                 f"{r['particles']} spheres" if r["seed"] == 1 else None)
        style = dict(color="k" if other else colors[r["particles"]], lw=1.6 if other else 1.0,
                     ls="--" if other else "-", label=label)
        a.plot(100 * c[:, 0], mobilised_friction_deg(c), **style)
        b.plot(100 * c[:, 0], 100 * c[:, 4], **style)
    a.set_xlabel("axial strain (%)")
    a.set_ylabel("mobilised friction angle (deg)")
    b.set_xlabel("axial strain (%)")
    b.set_ylabel("volumetric strain (%, dilation positive)")
    a.legend(fontsize=8)
    a.set_title(f"drained triaxial, 3D RVEs (chosen: {chosen} spheres)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)


def main(argv=None):
    global OUT, WORK  # the jobs (forked) read them
    ap = argparse.ArgumentParser(prog="bench.rve3d", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000])
    ap.add_argument("--seeds", type=int, default=3, help="seeds 1..N of each size")
    ap.add_argument("--pressure", type=float, default=4e5, help="the second confining pressure, Pa")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--packing-2d", default="rve/rve_400.yade.bin", help="the 2D packing of the cost comparison")
    ap.add_argument("--cost-steps", type=int, default=1000)
    ap.add_argument("--target", type=float, default=0.1, help="final axial strain of the tests")
    ap.add_argument("--out", default="docs/rve3d", help="results folder")
    ap.add_argument("--work", default="runs/rve3d", help="packings and raw tests")
    a = ap.parse_args(argv)
    OUT, WORK = a.out, a.work
    os.makedirs(OUT, exist_ok=True)
    os.makedirs(WORK, exist_ok=True)
    specs = [(n, s, 1e5) for n in sorted(a.sizes, reverse=True) for s in range(1, a.seeds + 1)]
    done = run_jobs(specs, a.jobs, a.target)
    failed = [r for r in done if "failed" in r]
    rows = sorted((r for r in done if "failed" not in r), key=lambda r: (r["particles"], r["seed"]))
    write_csv(os.path.join(OUT, "size_study.csv"), rows)
    chosen, band, stats = choose_size(rows)
    other = run_jobs([(chosen, 1, a.pressure)], 1, a.target)
    write_csv(os.path.join(OUT, "pressure.csv"), [r for r in rows if r["particles"] == chosen and r["seed"] == 1] + other)
    cost = cost_per_step(a.packing_2d, packing_path(1000 if 1000 in a.sizes else chosen, 1, 1e5), a.cost_steps, 5)
    summary = {"chosen_particles": chosen, "rule": "smallest size whose seeds' mean phi_peak and phi_cs lie within "
               "the range of the largest size's seeds", "largest_range": band,
               "per_size": {str(n): v for n, v in stats.items()}, "pressure_test": other[0], "failed": failed,
               "reference_2d": reference_2d()}
    with open(os.path.join(OUT, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(OUT, "cost.json"), "w") as f:
        json.dump(cost, f, indent=2)
    figure(rows + other, chosen, os.path.join(OUT, "triaxial.png"))
    print(f"chosen {chosen} spheres; cost 3D/2D {cost['ratio_3d_2d']:.2f}; wrote {OUT}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
