"""Command line: ``python -m multiscale run CASE.toml [--set section.key=value ...] [--out DIR]
[--workers N] [--resume DIR]``; builds model, material and output from a case and runs it.

Exit codes: 0 done, 1 a load step did not converge (results so far are valid), 2 a case error.
"""
import argparse
import dataclasses
import logging
import os
import signal
import sys
import time

from multiscale import cases, solver
from multiscale.cases import CaseError

log = logging.getLogger("multiscale")

# On --resume these may differ from the run's case.toml (newton.*: solver settings, e.g. to get
# past a hard step, or more relaxation for RVEs); anything else would change the history written.
RESUME_MAY_CHANGE = ("loading.target_axial_strain", "loading.steps", "material.workers",
                     "material.max_relax_steps", "material.max_unbalanced", "newton.")


def build_model(case):
    from multiscale import fem
    g = case.geometry
    if g.mesh_file:
        if not os.path.isfile(g.mesh_file):
            raise CaseError(f"geometry.mesh_file: file not found: {g.mesh_file}")
        try:
            msh = fem.read_mesh(g.mesh_file)
        except (RuntimeError, ValueError) as exc:
            raise CaseError(f"geometry.mesh_file: {exc}") from exc
    else:
        msh = fem.create_rectangle(g.width, g.height, g.nx, g.ny)
    try:
        return fem.Model(msh, case.boundary.platens, case.boundary.confining_pressure)
    except ValueError as exc:  # e.g. no bottom-centre node for smooth platens
        raise CaseError(f"geometry: {exc}") from exc


def build_material(case, n_points):
    """The material from the case: linear elastic starts at the isotropic confining stress;
    the RVE pool loads its packing (already consolidated at the confining pressure)."""
    m = case.material
    if m.type == "linear_elastic":
        from multiscale.material import LinearElastic
        p = case.boundary.confining_pressure
        return LinearElastic(n_points, m.young, m.poisson, initial_stress=(-p, -p, 0.0))
    if not os.path.isfile(m.packing):
        raise CaseError(f"material.packing: file not found: {m.packing}")
    from multiscale.pool import RvePool
    try:
        pool = RvePool(m.packing, n_points, workers=m.workers or None, dem_steps_per_strain=m.dem_steps_per_strain,
                       min_dem_steps=m.min_dem_steps, trial_mode=m.trial_mode, max_unbalanced=m.max_unbalanced,
                       max_relax_steps=m.max_relax_steps, tangent=m.tangent, probe_strain=m.probe_strain,
                       skip_below=m.skip_strain_change)
    except ValueError as exc:  # e.g. a packing whose time step is unstable
        raise CaseError(f"material.packing: {exc}") from exc
    log.info("RVE pool: %d RVEs on %d workers (process groups %s)", n_points, pool.n_workers,
             " ".join(str(p.pid) for p in pool.procs))
    return pool


def run_case(case, out_dir, resume=False, material=None, console=True):
    """Run (or, with resume, continue from out_dir/checkpoint) a case into out_dir; returns the
    final solver.State. A material passed in is used instead of build_material and not closed."""
    from multiscale.output import RunOutput, remove_logging, setup_logging
    os.makedirs(out_dir, exist_ok=True)
    handlers = setup_logging(out_dir, console)
    own_material = material is None
    output = None
    try:
        model = build_model(case)
        if own_material:
            material = build_material(case, model.n_points)
        checkpoint_dir = os.path.join(out_dir, "checkpoint")
        state = None
        if resume:
            path = solver.latest_checkpoint(checkpoint_dir)
            if path is None:
                raise CaseError(f"--resume: no checkpoint in {checkpoint_dir}")
            state = solver.load_checkpoint(path, model, material)
            log.info("resuming from %s (step %d, axial strain %.5f)", path, state.step, state.axial_strain)
        output = RunOutput(out_dir, case, cases.to_toml(case), model, None if state is None else state.step)
        lo = case.loading
        log.info("run %s: %d Gauss points, platens %s, confining %g Pa, increment %g, target %g",
                 out_dir, model.n_points, case.boundary.platens, case.boundary.confining_pressure,
                 lo.axial_strain_increment, lo.target_axial_strain)
        started, output_seconds = time.perf_counter(), [0.0]

        def on_step(*args):
            t = time.perf_counter()
            output.write_step(*args)
            output_seconds[0] += time.perf_counter() - t

        try:
            return solver.run(model, material, solver.NewtonSettings(**dataclasses.asdict(case.newton)),
                              lo.axial_strain_increment, target_strain=lo.target_axial_strain,
                              n_steps=lo.steps or None, state=state, on_step=on_step,
                              on_iteration=output.log_iteration, checkpoint_dir=checkpoint_dir,
                              checkpoint_every=case.output.checkpoint_every)
        finally:
            _log_time_split(material, time.perf_counter() - started, output_seconds[0])
    finally:
        if output is not None:
            output.close()
        if own_material and material is not None:
            material.close()
        remove_logging(handlers)


def _log_time_split(material, total, output_seconds):
    """Where the time of the run went (RVE pools report their own timings)."""
    t = getattr(material, "timing", None)
    if not t or total <= 0:
        return
    waits = t["wall_seconds"] + t["commit_seconds"]
    log.info("time split over %.1f s: waiting for RVE trials %.1f s (%.0f %%; DEM stepping %.1f s summed over "
             "workers), commits %.1f s, output %.1f s (%.0f %%), FEM assembly, solves and the rest %.1f s (%.0f %%); "
             "%d trials, %d RVE runs skipped as unchanged", total, t["wall_seconds"], 100 * t["wall_seconds"] / total, t["dem_seconds"],
             t["commit_seconds"], output_seconds, 100 * output_seconds / total, total - waits - output_seconds,
             100 * (total - waits - output_seconds) / total, t["trials"], t.get("skipped", 0))


def _cmd_run(args):
    case = cases.load(args.case, args.set)
    if args.workers is not None:
        if args.workers < 0:
            raise CaseError(f"--workers must be >= 0, got {args.workers}")
        case = dataclasses.replace(case, material=dataclasses.replace(case.material, workers=args.workers))
    if args.resume:
        out = args.resume
        previous = os.path.join(out, "case.toml")
        if not os.path.isfile(previous):
            raise CaseError(f"--resume: {previous} not found")
        changed = [k for k in cases.differences(case, cases.load(previous))
                   if not any(k == m or (m.endswith(".") and k.startswith(m)) for m in RESUME_MAY_CHANGE)]
        if changed:
            raise CaseError(f"--resume: the case differs from {previous} in {', '.join(changed)} "
                            f"(only {', '.join(RESUME_MAY_CHANGE)} may change)")
    else:
        stem = os.path.splitext(os.path.basename(args.case))[0]
        out = args.out or os.path.join("runs", f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}")
        if os.path.isdir(out) and os.listdir(out):
            raise CaseError(f"--out {out} exists and is not empty (use --resume {out} to continue it)")
    run_case(case, out, resume=bool(args.resume))
    return 0


def _cmd_figures(args):
    from multiscale import report
    summary = report.paper_figures(args.smooth, args.rough, args.element, args.out, args.nx, args.width)
    if not any(k in summary for k in ("smooth", "rough")):
        raise CaseError(f"figures: neither {args.smooth} nor {args.rough} holds a platen.csv")
    print(report.describe(summary))
    print(f"figures and summary.json in {args.out}")
    return 0


def _terminate(signum, frame):
    # batch schedulers send SIGTERM before they kill: unwind, so the pool stops its workers
    # and the files stay whole (the last checkpoint is what --resume continues from)
    raise SystemExit(128 + signum)


def main(argv=None):
    signal.signal(signal.SIGTERM, _terminate)
    parser = argparse.ArgumentParser(prog="python -m multiscale", description="FEMxDEM multiscale simulator")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run a case file")
    p.add_argument("case", help="TOML case file")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a case value (TOML syntax; bare words are strings)")
    p.add_argument("--out", help="run folder (default runs/<case>-<time>)")
    p.add_argument("--workers", type=int, help="RVE worker processes (0 = number of cores)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    p.set_defaults(func=_cmd_run)
    f = sub.add_parser("figures", help="the paper's figures and numbers from run folders (nothing is re-run)")
    f.add_argument("--smooth", default="runs/biaxial-smooth", help="smooth-platen run folder")
    f.add_argument("--rough", default="runs/biaxial-rough", help="rough-platen run folder")
    f.add_argument("--element", default="runs/rve-biaxial", help="pure-DEM element-test folder")
    f.add_argument("--out", default="docs/paper", help="folder for figures and summary.json")
    f.add_argument("--nx", type=int, default=8, help="elements across the width (band width in elements)")
    f.add_argument("--width", type=float, default=0.05, help="specimen width, m")
    f.set_defaults(func=_cmd_figures)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CaseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except solver.ConvergenceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
