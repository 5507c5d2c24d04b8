"""Load stepping and Newton iterations of the biaxial test, with cut-backs and checkpoints.

One load step prescribes the top-platen increment u_y = -h * H0 (h the axial-strain
increment, H0 the initial height) and iterates from the last converged state:
evaluate the material at the Gauss-point strain increments of the accumulated du,
assemble, solve the correction. A step is accepted only when it converged with
finite material data; otherwise nothing is committed or moved, and the increment
is cut and retried. All state lives in numpy arrays in ``State``.
"""
import dataclasses
import logging
import os
import shutil
import time

import numpy as np

from multiscale.cases import Newton
from multiscale.material import MaterialError, TrialError, mandel_to_tensor

log = logging.getLogger("multiscale")

RECORD_FIELDS = ("step", "axial_strain", "platen_stress", "lateral_stress", "newton_iterations",
                 "cutbacks", "residual", "noise_floor", "carried", "dem_steps_total", "max_unbalanced",
                 "wall_time_s")


class ConvergenceError(RuntimeError):
    """A load step failed even after all allowed cut-backs."""


# one source of truth: the Newton defaults and ranges live in the case schema
NewtonSettings = Newton


@dataclasses.dataclass
class State:
    """Everything needed to continue a run (what a checkpoint holds besides the mesh and material)."""
    strain: np.ndarray            # accumulated total strain per Gauss point, Mandel (n, 3)
    step_size: float              # axial-strain increment allowed for the next step
    step: int = 0                 # converged steps so far
    axial_strain: float = 0.0     # sum of converged increments (w.r.t. H0, compression positive)
    records: list = dataclasses.field(default_factory=list)
    residual: np.ndarray = None   # free residual vector of the last accepted iterate

    @classmethod
    def initial(cls, n_points, step_size):
        return cls(strain=np.zeros((n_points, 3)), step_size=float(step_size))


def shear_strain(strain):
    """sqrt(2 dev(e):dev(e)) of 2D Mandel strains (dev with the 2D trace, as in the Escript code)."""
    t = mandel_to_tensor(strain)
    dev = t - 0.5 * np.trace(t, axis1=-2, axis2=-1)[..., None, None] * np.eye(2)
    return np.sqrt(2.0 * np.einsum("...ij,...ij->...", dev, dev))


def _max_unbalanced(material):
    """Largest unbalanced-force ratio of the accepted trial (0 for materials without one)."""
    d = getattr(material, "diagnostics", None) or {}
    return float(np.max(d["unbalanced"])) if "unbalanced" in d else 0.0


def _dem_steps(material):
    d = getattr(material, "diagnostics", None) or {}
    return int(np.sum(d["dem_steps"])) if "dem_steps" in d else 0


def newton_step(model, material, increment, settings, on_iteration=None, step=0, attempt=0, nominal=None,
                previous=None):
    """Try one load step of axial-strain increment ``increment`` from the converged state.

    The displacement criterion compares the correction with the displacement of a
    nominal step (``nominal``, default ``increment``): the DEM's stress carries a
    small noise floor, and measured against a cut-back's tiny increment even a
    balanced state would never pass.

    The residual tolerance is residual_rtol, raised to noise_factor x the material's
    noise floor (capped at residual_cap): the change of the free residual between the
    last accepted iterate (``previous``) and the same state re-evaluated at iteration 0.
    That change is what re-running the DEM alone does; the imbalance a step accepted
    is not part of it, so it cannot ratchet up from step to step.

    Returns a dict (converged, iterations, residual, dem_steps, reason, stress).
    On success model.du holds the increment and the material's last trial is
    the converged state (not yet committed)."""
    material.rollback()
    model.du.x.array[:] = 0.0
    model.set_platen_displacement(-increment * model.H0)
    dem_steps = 0
    reference = None
    res = np.inf
    omega, last_delta = 1.0, None  # Aitken relaxation factor and the last free correction
    history = []                   # Anderson: (iterate, correction) pairs, newest last
    carry_from = min(settings.carry_after or settings.max_iterations, settings.max_iterations)
    for it in range(settings.max_iterations):
        try:
            stress, tangent = material.evaluate(model.strain_increment())
        except MaterialError as exc:
            return dict(converged=False, iterations=it + 1, residual=res, dem_steps=dem_steps,
                        reason=str(exc), fatal=not isinstance(exc, TrialError))
        dem_steps += _dem_steps(material)
        if not (np.all(np.isfinite(stress)) and np.all(np.isfinite(tangent))):
            return dict(converged=False, iterations=it + 1, residual=res, dem_steps=dem_steps,
                        reason="material returned NaN/inf")
        model.set_gauss(stress, tangent)
        delta, r_free, f_int = model.newton_correction()
        res = r_free / f_int if f_int > 0 else r_free
        norm_du = np.linalg.norm(model.du.x.array)
        norm_delta = np.linalg.norm(delta)
        norm_du *= max(1.0, (nominal or increment) / increment)
        du_rel = norm_delta / norm_du if norm_du > 0 else (0.0 if norm_delta == 0 else np.inf)
        log.debug("step %d attempt %d iter %d: residual %.3e du %.3e", step, attempt, it, res, du_rel)
        if on_iteration is not None:
            on_iteration(step, attempt, it, res, du_rel)
        if not np.all(np.isfinite(delta)):
            return dict(converged=False, iterations=it + 1, residual=res, dem_steps=dem_steps,
                        reason="linear solve gave NaN/inf")
        if it == 0:
            # the converged state re-evaluated before the platen moves: how far its residual
            # moved is the material's noise here (DEM trials of nearly equal increments differ)
            same = previous is not None and previous.shape == model.free_residual.shape
            floor = np.linalg.norm(model.free_residual - previous) / f_int if same and f_int > 0 else 0.0
        # du is the state the material was evaluated at; accept it when it is in
        # balance and the next correction is negligible (no extra DEM evaluation).
        tolerance = min(max(settings.residual_rtol, settings.noise_factor * floor), settings.residual_cap)
        moved_little = du_rel < settings.displacement_rtol
        if settings.criterion == "displacement":
            # the paper's criterion: the iterate no longer moves; the residual left is the
            # DEM's chaotic response to tiny strain changes, bounded by residual_cap
            balanced = it > 0 and moved_little and res < settings.residual_cap
        else:
            balanced = it > 0 and moved_little and res < tolerance
        # opt-in, as in the original code past the peak: from iteration carry_after on, an iterate
        # whose imbalance is under the cap is taken, and the step is flagged as carrying it into the
        # next. Iterating on beyond that (rather than cutting back) lets an RVE collapse that the
        # committed state holds play out: a cut-back would start it again.
        carried = (not balanced and settings.carry_imbalance and it >= carry_from - 1
                   and res < settings.residual_cap)
        if balanced or carried:
            return dict(converged=True, iterations=it + 1, residual=res, dem_steps=dem_steps, carried=carried,
                        reason="", stress=stress, floor=floor, residual_vector=model.free_residual.copy())
        # Iteration 0 is in balance before the platen moves; the first residual after
        # the prescribed increment is the reference for divergence.
        if it == 1:
            reference = max(res, 1e-300)
        elif it > 1 and res > settings.divergence_factor * reference:
            return dict(converged=False, iterations=it + 1, residual=res, dem_steps=dem_steps,
                        reason=f"residual diverged ({res:.3e} > {settings.divergence_factor:g} x {reference:.3e})")
        if settings.acceleration == "anderson" and it > 0:
            # Anderson mixing over the last corrections: a multi-secant update of the stiff RVE
            # tangent in several directions at once, where Aitken fits one factor to all
            # (on the reduced benchmark it did not beat Aitken: docs/speed_accuracy.md)
            x, f = model.du.x.array.copy(), -delta
            history.append((x, f))
            del history[:-settings.anderson_depth - 1]
            step_vec = f
            if len(history) > 1:
                xs, fs = (np.array([h[k] for h in history]) for k in (0, 1))
                dx, df = np.diff(xs, axis=0).T, np.diff(fs, axis=0).T
                gamma = np.linalg.lstsq(df, f, rcond=1e-10)[0]
                step_vec = f - (dx + df) @ gamma
            model.du.x.array[:] += step_vec
            continue
        if settings.acceleration == "aitken" and it > 0:
            # Aitken's delta-squared on the corrections: the RVE (elastic) tangent is stiffer than
            # the material's response, so plain corrections fall short by a steady ratio
            if last_delta is not None:
                diff = delta - last_delta
                dd = float(diff @ diff)
                if dd > 0:
                    omega = float(np.clip(-omega * (last_delta @ diff) / dd, 0.1, 10.0))
            last_delta = delta.copy()
        model.du.x.array[:] -= omega * delta if it > 0 else delta
    return dict(converged=False, iterations=settings.max_iterations, residual=res, dem_steps=dem_steps,
                reason=f"no convergence in {settings.max_iterations} iterations (residual {res:.3e})")


def run(model, material, settings, increment, target_strain=None, n_steps=None, state=None,
        on_step=None, on_iteration=None, checkpoint_dir=None, checkpoint_every=0):
    """Load-step until ``target_strain`` (axial, compression positive) or ``n_steps``
    converged steps in total, whichever comes first. Returns the final State.

    on_step(model, material, state, record, stress) is called after each converged step,
    on_iteration(step, attempt, iteration, residual, du) after each Newton iteration."""
    if target_strain is None and n_steps is None:
        raise ValueError("give target_strain or n_steps")
    if not increment > 0:
        raise ValueError(f"increment must be > 0, got {increment}")
    state = State.initial(model.n_points, increment) if state is None else state
    t_start, strain_start = time.time(), state.axial_strain

    def done():
        if n_steps is not None and state.step >= n_steps:
            return True
        return target_strain is not None and target_strain - state.axial_strain <= 1e-9 * increment

    while not done():
        t0 = time.time()
        step = state.step + 1
        h = state.step_size
        if target_strain is not None:
            h = min(h, target_strain - state.axial_strain)
        cutbacks, dem_steps = 0, 0
        while True:
            result = newton_step(model, material, h, settings, on_iteration, step, cutbacks, nominal=increment,
                                 previous=state.residual)
            dem_steps += result["dem_steps"]
            if result["converged"]:
                break
            if cutbacks >= settings.max_cutbacks or result.get("fatal"):
                if checkpoint_dir is not None and checkpoint_every:
                    save_checkpoint(checkpoint_dir, model, material, state)  # the last converged state
                how = "(a smaller increment would not help)" if result.get("fatal") else f"after {cutbacks} cut-backs"
                raise ConvergenceError(
                    f"step {step} (axial strain {state.axial_strain:.6g} + {h:.3g}) failed {how}: "
                    f"{result['reason']}; results up to step {state.step} are valid")
            cutbacks += 1
            log.warning("step %d: %s; cutting the increment %.3g -> %.3g (cut-back %d of %d)", step,
                        result["reason"], h, h * settings.cutback_factor, cutbacks, settings.max_cutbacks)
            h *= settings.cutback_factor

        if result["carried"]:
            log.warning("step %d: not in balance after %d iterations; its imbalance %.3g (under the cap %g) "
                        "is carried into the next step (newton.carry_imbalance)", step, result["iterations"],
                        result["residual"], settings.residual_cap)
        material.commit()
        state.residual = result["residual_vector"]
        state.strain = state.strain + model.strain_increment()
        model.move_mesh()
        stress = result["stress"]
        state.step = step
        state.axial_strain += h
        # Grow back (by doubling, never beyond nominal) only after a step that needed no cut.
        state.step_size = h if cutbacks else min(2.0 * state.step_size, increment)
        record = dict(step=step, axial_strain=state.axial_strain, platen_stress=model.platen_stress(),
                      lateral_stress=model.lateral_stress(stress), newton_iterations=result["iterations"],
                      cutbacks=cutbacks, residual=result["residual"], noise_floor=result["floor"],
                      carried=int(result["carried"]),
                      dem_steps_total=dem_steps,
                      max_unbalanced=_max_unbalanced(material), wall_time_s=time.time() - t0)
        state.records.append(record)
        if on_step is not None:
            on_step(model, material, state, record, stress)
        if checkpoint_dir is not None and checkpoint_every and step % checkpoint_every == 0:
            save_checkpoint(checkpoint_dir, model, material, state)
        elapsed = time.time() - t_start
        eta = _eta(elapsed, state, strain_start, target_strain, n_steps)
        log.info("step %4d  axial strain %.5f  iterations %2d  residual %.2e  cut-backs %d  "
                 "platen %.4g Pa  elapsed %.1f s  ETA %s", step, state.axial_strain, result["iterations"],
                 result["residual"], cutbacks, record["platen_stress"], elapsed, eta)
    if checkpoint_dir is not None and checkpoint_every and state.step % checkpoint_every:
        save_checkpoint(checkpoint_dir, model, material, state)
    return state


def _eta(elapsed, state, strain_start, target_strain, n_steps):
    done = state.axial_strain - strain_start
    if target_strain is not None and done > 0:
        return f"{elapsed / done * max(target_strain - state.axial_strain, 0.0):.0f} s"
    if n_steps is not None:
        steps_done = len(state.records)
        return f"{elapsed / max(steps_done, 1) * max(n_steps - state.step, 0):.0f} s"
    return "?"


# ---------------------------------------------------------------- checkpoints

def save_checkpoint(directory, model, material, state):
    """Write directory/step_NNNNNN atomically (temp folder, then rename); keep the two newest."""
    os.makedirs(directory, exist_ok=True)
    final = os.path.join(directory, f"step_{state.step:06d}")
    if os.path.isdir(final):
        return final  # a step index names one converged state; it is written already
    tmp = os.path.join(directory, f".tmp_step_{state.step:06d}")
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    rec = {f"record_{k}": np.array([r[k] for r in state.records]) for k in RECORD_FIELDS}
    np.savez(os.path.join(tmp, "fem.npz"), coordinates=model.coordinates(), strain=state.strain,
             step=state.step, axial_strain=state.axial_strain, step_size=state.step_size,
             residual=np.zeros(0) if state.residual is None else state.residual, **rec)
    material.save_state(tmp)
    os.rename(tmp, final)
    for old in sorted(_complete_checkpoints(directory))[:-2]:
        shutil.rmtree(os.path.join(directory, old), ignore_errors=True)
    return final


def _complete_checkpoints(directory):
    if not os.path.isdir(directory):
        return []
    return [d for d in os.listdir(directory) if d.startswith("step_")]


def latest_checkpoint(directory):
    """Path of the newest complete checkpoint in directory, or None."""
    names = sorted(_complete_checkpoints(directory))
    return os.path.join(directory, names[-1]) if names else None


def load_checkpoint(path, model, material):
    """Restore mesh coordinates and the material from a checkpoint folder; return the State."""
    with np.load(os.path.join(path, "fem.npz")) as z:
        model.set_coordinates(z["coordinates"])
        n = int(z["step"])
        # a column added since the checkpoint was written reads as 0
        records = [{k: z[f"record_{k}"][i].item() if f"record_{k}" in z else 0 for k in RECORD_FIELDS}
                   for i in range(n)]
        state = State(strain=z["strain"].copy(), step_size=float(z["step_size"]), step=n,
                      axial_strain=float(z["axial_strain"]), records=records,
                      residual=z["residual"].copy() if "residual" in z and z["residual"].size else None)
    material.load_state(path)
    return state
