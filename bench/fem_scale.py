"""Where the serial FEM stands at the original's 3D size (cases/triaxial_rough_8192.toml: 8 x 8 x 16
twenty-node hexahedra x 2x2x2 Gauss points = 8,192 RVEs), and whether it must go distributed.

Each size runs in a fresh process (its peak resident memory is the driver's alone): the triaxial
prism with rough platens and the linear-elastic material (the FEM's cost does not depend on the
material's answer), built by run.build_problem / build_material as a run builds it, and the first
Newton iterations of step 1 timed part by part along fem.Model.newton_correction: the Gauss-point
strain, the material and the write of its stress and tangent, the residual (with the internal
force's norm), the tangent's assembly, the lifting of the Dirichlet values, the LU factorisation
(ksp.setUp) and the solve; then newton_correction itself, whole, as a check on the sum. At 8 x 8 x 16
iterative PETSc solvers are timed on the same system against the LU's correction.

The decision: the FEM's seconds per Newton iteration against the DEM's on 80 and 1,000 cores,
from DEM_STEP_S (one 3D RVE's DEM step), DEM_STEPS_PER_PASS and PASSES_PER_STEP, and the rough paper
run's Newton iterations per step (docs/paper/summary.json). Writes docs/triaxial/fem_scale.json and
fem_scale.csv (wall times: this machine's two cores, shared with other engineers' runs).

    .venv/bin/python -m bench.fem_scale
"""
import argparse
import csv
import json
import math
import os
import resource
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASE = "cases/triaxial_elastic.toml"
SIZES = ((2, 2, 4), (4, 4, 8), (8, 8, 16), (12, 12, 24))
ALTERNATIVES_AT = (8, 8, 16)
REPEATS = 3  # timed iterations after the first (which also warms the caches)
PARTS = ("strain", "material", "set_gauss", "residual", "tangent", "lifting", "factorisation", "solve")
LINEAR_RTOL = 1e-9  # of the iterative solvers: their correction within 1e-8 of the LU's (recorded)

# One 3D RVE's DEM step, 1,000-sphere packing: a first measurement (another engineer is measuring it
# properly): replace it here
DEM_STEP_S = 0.56e-3
DEM_STEPS_PER_PASS = 51
PASSES_PER_STEP = 1.6
STEPS = 100  # the original's case: 100 steps to 10 % axial strain
CORES = (16, 80, 1000)
RVES = 8192
# the original's wall times (Guo & Zhao): 4.5 days on 16 cores, under 24 h on 80
ORIGINAL_S = {16: 4.5 * 86400, 80: 24 * 3600}
SERIAL_SHARE_LIMIT = 0.10  # the FEM stays serial where it is under this share of a step at 1,000 cores


def rss_bytes():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


def timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t


def iteration(model, material, first):
    """One Newton iteration along Model.newton_correction, part by part: (wall seconds per part,
    processor seconds per part (all threads), delta, the right-hand side solved)."""
    from dolfinx.fem import petsc
    from petsc4py import PETSc
    from multiscale.fem import compat
    wall, cpu = {}, {}

    def part(name, fn, *args):
        c, t = time.process_time(), time.perf_counter()
        out = fn(*args)
        wall[name], cpu[name] = time.perf_counter() - t, time.process_time() - c
        return out

    def lifting(b):
        x0 = compat.petsc_vec(model.du)
        petsc.apply_lifting(b, [model.jacobian_form], [model.bcs], [x0], -1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        petsc.set_bc(b, model.bcs, x0, -1.0)

    strain = part("strain", model.strain_increment)
    stress, tangent = part("material", material.evaluate, strain)
    part("set_gauss", model.set_gauss, stress, tangent)
    b = part("residual", model._residual_norms)[2]
    A = part("tangent", model.assemble_jacobian)
    part("lifting", lifting, b)
    model.ksp.setOperators(A)
    part("factorisation", model.ksp.setUp)
    part("solve", model.ksp.solve, b, model._x)
    delta = model._x.array.copy()
    if first:  # an elastic body is in balance after it: later iterations re-solve the same system
        model.du.x.array[:] -= delta
    return wall, cpu, delta, b.copy()


def rigid_modes(model):
    """The six rigid-body motions interpolated into the displacement space, orthonormalised: the
    near null space of elasticity for smoothed aggregation."""
    from dolfinx import fem
    from petsc4py import PETSc
    from multiscale.fem import compat
    modes = []
    fields = (lambda x: (1 + 0 * x[0], 0 * x[0], 0 * x[0]), lambda x: (0 * x[0], 1 + 0 * x[0], 0 * x[0]),
              lambda x: (0 * x[0], 0 * x[0], 1 + 0 * x[0]), lambda x: (-x[1], x[0], 0 * x[0]),
              lambda x: (0 * x[0], -x[2], x[1]), lambda x: (x[2], 0 * x[0], -x[0]))
    for f in fields:
        u = fem.Function(model.V)
        u.interpolate(lambda x, f=f: np.stack(f(x)))
        modes.append(compat.petsc_vec(u).copy())
    basis = np.linalg.qr(np.array([m.array for m in modes]).T)[0].T
    for m, q in zip(modes, basis):
        m.array[:] = q
    return PETSc.NullSpace().create(vectors=modes)


def alternatives(model, b, lu_delta):
    """Iterative PETSc solvers on the last iteration's system: setup and solve seconds, iterations,
    and how far their correction lies from the LU's (relative, 2-norm)."""
    from petsc4py import PETSc
    A = model.assemble_jacobian()
    A.setNearNullSpace(rigid_modes(model))
    rows = []
    for name, ksp_type, pc_type in (("cg + gamg (rigid-body near null space)", "cg", "gamg"),
                                    ("cg + hypre boomeramg", "cg", "hypre"),
                                    ("cg + icc(0)", "cg", "icc")):
        ksp = PETSc.KSP().create(PETSc.COMM_SELF)
        ksp.setType(ksp_type)
        ksp.getPC().setType(pc_type)
        ksp.setTolerances(rtol=LINEAR_RTOL, atol=0.0, max_it=20000)
        ksp.setOperators(A)
        c = time.process_time()
        _, setup = timed(ksp.setUp)
        x = b.duplicate()
        _, solve = timed(ksp.solve, b, x)
        cpu = time.process_time() - c
        diff = float(np.linalg.norm(x.array - lu_delta) / np.linalg.norm(lu_delta))
        rows.append({"solver": name, "rtol": LINEAR_RTOL, "setup_s": round(setup, 4), "solve_s": round(solve, 4),
                     "cpu_s": round(cpu, 4), "iterations": ksp.getIterationNumber(),
                     "converged": ksp.getConvergedReason() > 0, "relative_difference_from_lu": diff})
        print("alternative", rows[-1], flush=True)
    return rows


def measure(nx, ny, nz, with_alternatives):
    """One size in this process: a dict of its figures."""
    from multiscale import cases, run
    from multiscale.fem.system import lu_solver_type
    os.chdir(ROOT)
    base = rss_bytes()
    case = cases.load(os.path.join(ROOT, CASE), [f"problem.nx={nx}", f"problem.ny={ny}", f"problem.nz={nz}",
                                                 "problem.platens=rough"])
    (problem, model), build = timed(run.build_problem, case)
    material = run.build_material(case, problem, model.n_points, model.strain_size)
    h = case.loading.increment
    model.set_load(h, h)
    walls, cpus = [], []
    for it in range(REPEATS + 1):
        wall, cpu, delta, b = iteration(model, material, it == 0)
        if it == 0:
            lu_delta, lu_b = delta, b
        else:
            walls.append(wall)
            cpus.append(cpu)
    _, whole = timed(model.newton_correction)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    A = model._A
    info = A.getInfo()
    out = {"hexahedra": f"{nx}x{ny}x{nz}", "cells": model.n_cells, "gauss_points": model.n_points,
           "dofs": model.V.dofmap.index_map.size_local * model.V.dofmap.index_map_bs,
           "jacobian_nonzeros": int(info["nz_used"]), "lu": lu_solver_type(), "build_s": round(build, 3)}
    out.update({f"{p}_s": float(np.median([w[p] for w in walls])) for p in PARTS})
    out["iteration_s"] = sum(out[f"{p}_s"] for p in PARTS)
    out["iteration_cpu_s"] = float(np.median([sum(c.values()) for c in cpus]))
    out.update({f"{p}_cpu_s": float(np.median([c[p] for c in cpus])) for p in PARTS})
    out["newton_correction_s"] = whole
    out.update({"driver_rss_before_build_bytes": base, "driver_peak_rss_bytes": peak,
                "driver_bytes_per_cell": (peak - base) / model.n_cells,
                "load_average_1min": os.getloadavg()[0]})  # what else ran: the machine is shared
    if with_alternatives:
        out["alternatives"] = alternatives(model, lu_b, lu_delta)
    return out


def iterations_per_step():
    """Newton iterations per step of the rough paper run (2D: the 3D case's are not measured yet)."""
    with open(os.path.join(ROOT, "docs", "paper", "summary.json")) as f:
        return float(json.load(f)["rough"]["newton_iterations_per_nominal_step"])


def decision(row, iters):
    """The FEM's and the DEM's seconds per Newton iteration at 8,192 RVEs on each core count, the FEM's
    share, and the 100-step case's wall time (FEM serial, the workers waiting on it): for the FEM's
    wall time as measured and for its processor time (what it would take on an idle core; the
    figure most favourable to keeping it serial); and, as arithmetic on the measured parts, the
    processor time without the tangent's assembly and factorisation (a modified Newton that keeps
    the factors: whether the Newton iterations then converge is not measured here)."""
    dem_core_s = RVES * DEM_STEP_S * DEM_STEPS_PER_PASS * PASSES_PER_STEP / iters  # an iteration, one core
    out = []
    kept = row["iteration_cpu_s"] - row["tangent_cpu_s"] - row["factorisation_cpu_s"]
    for basis, fem in (("wall", row["iteration_s"]), ("processor", row["iteration_cpu_s"]),
                       ("processor, tangent and LU factors kept", kept)):
        for cores in CORES:
            dem = dem_core_s / cores
            rec = {"fem_time": basis, "cores": cores, "dem_s_per_iteration": dem, "fem_s_per_iteration": fem,
                   "fem_share": fem / (fem + dem), "wall_100_steps_h": STEPS * iters * (fem + dem) / 3600,
                   "wall_100_steps_dem_only_h": STEPS * iters * dem / 3600,
                   "original_wall_h": ORIGINAL_S[cores] / 3600 if cores in ORIGINAL_S else None}
            out.append(rec)
    return out


def child(nx, ny, nz, alt):
    sys.stdout.write("RESULT " + json.dumps(measure(nx, ny, nz, alt)) + "\n")


OUT = os.path.join(ROOT, "docs", "triaxial", "fem_scale.json")


def measure_all():
    """Every size in a fresh process: their rows, the alternatives' in theirs."""
    rows = []
    for size in SIZES:
        cmd = [sys.executable, "-m", "bench.fem_scale", "--one", *map(str, size)]
        cmd += ["--alternatives"] if size == ALTERNATIVES_AT else []
        done = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
        rows.append(json.loads([ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")][-1][7:]))
        print({k: v for k, v in rows[-1].items() if k != "alternatives"}, flush=True)
    return rows


def summarise(rows, alternatives):
    """The file's content: the sizes, the alternatives, the memory per cell, the model, the decision."""
    from multiscale import fem
    at = next(r for r in rows if r["hexahedra"] == "x".join(map(str, ALTERNATIVES_AT)))
    iters = iterations_per_step()
    table = decision(at, iters)
    share = next(r["fem_share"] for r in table if r["cores"] == 1000 and r["fem_time"] == "processor")
    kept = next(r["fem_share"] for r in table if r["cores"] == 1000 and r["fem_time"].startswith("processor, "))
    # how much faster than its serial processor time the FEM must get to be SERIAL_SHARE_LIMIT of an
    # iteration on 1,000 cores
    dem = next(r["dem_s_per_iteration"] for r in table if r["cores"] == 1000)
    speedup = at["iteration_cpu_s"] / (dem * SERIAL_SHARE_LIMIT / (1 - SERIAL_SHARE_LIMIT))
    big = rows[-1]  # the factorisation's processor time against the dofs, between at and the largest
    exponent = math.log(big["factorisation_cpu_s"] / at["factorisation_cpu_s"]) / math.log(big["dofs"] / at["dofs"])
    per_cell = (rows[-1]["driver_peak_rss_bytes"] - rows[-1]["driver_rss_before_build_bytes"]) / rows[-1]["cells"]
    return {"command": ".venv/bin/python -m bench.fem_scale (from the repository root); --decide redoes the "
                       "projection from this file's timings (a new DEM_STEP_S)", "case": CASE,
            "platens": "rough", "material": "linear_elastic", "dolfinx": ".".join(map(str, fem.DOLFINX_VERSION)),
            "timing": "median of %d Newton iterations of step 1 after a first one, seconds; this machine's 2 "
                      "cores, shared with other engineers' runs" % REPEATS,
            "sizes": rows, "alternatives_at": at["hexahedra"], "alternatives": alternatives,
            "driver_bytes_per_cell_largest": per_cell,
            "model": {"dem_step_s": DEM_STEP_S, "dem_steps_per_pass": DEM_STEPS_PER_PASS,
                      "passes_per_step": PASSES_PER_STEP, "newton_iterations_per_step": iters,
                      "newton_iterations_from": "docs/paper/summary.json rough (2D paper run)",
                      "rves": RVES, "steps": STEPS, "serial_share_limit": SERIAL_SHARE_LIMIT},
            "projection": table, "fem_share_at_1000_cores": share,
            "fem_speedup_for_limit_at_1000_cores": speedup,
            "factorisation_share_at": {"wall": at["factorisation_s"] / at["iteration_s"],
                                       "processor": at["factorisation_cpu_s"] / at["iteration_cpu_s"]},
            "factorisation_exponent_in_dofs": exponent,
            "alternatives_largest_difference": max(r["relative_difference_from_lu"] for r in alternatives),
            "fem_share_at_1000_cores_factors_kept": kept,
            "decision": "serial" if share < SERIAL_SHARE_LIMIT else "distributed"}


def main():
    a = argparse.ArgumentParser()
    a.add_argument("--one", type=int, nargs=3, help="measure one size in this process (internal)")
    a.add_argument("--alternatives", action="store_true")
    a.add_argument("--decide", action="store_true", help="only the projection, from the committed timings")
    args = a.parse_args()
    if args.one:
        return child(*args.one, args.alternatives)
    if args.decide:
        with open(OUT) as f:
            old = json.load(f)
        rows, alternatives = old["sizes"], old["alternatives"]
    else:
        rows = measure_all()
        alternatives = next(r.pop("alternatives") for r in rows if "alternatives" in r)
    out = summarise(rows, alternatives)
    with open(OUT, "w") as f:
        json.dump(out, f, indent=1)
    with open(OUT.replace(".json", ".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    share = round(out["fem_share_at_1000_cores"], 4)
    print(json.dumps(out["projection"], indent=1), "\nFEM share at 1,000 cores", share, out["decision"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
