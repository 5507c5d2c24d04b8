"""Prepare the RVE packing of Guo & Zhao's biaxial study.

Recipe: a loose periodic 2D cloud of disks (radii uniform in [radius_min,
radius_max]), isotropically consolidated without friction to ``pressure`` by
PeriTriaxController (frictionless consolidation gives the dense state), then
friction is switched on, velocities are zeroed, the cell transformation is
reset and the packing is saved with its metadata.

With rolling_stiffness and rolling_friction (alpha_r, eta_r) the disks are of
dem.rolling_material and the engines carry YADE's moment law; the rolling
strength, like friction, is switched on only after the consolidation. Off (the
default), the recipe, its packings' numbers and their metadata are those without the option.

With dim = 3 the cloud is of free spheres in a periodic box (yade_scripts.dem3d), consolidated
in all three directions; the recipe is otherwise the same. The 2D recipe (dim = 2, the default)
and its metadata are those from before the option.

    python -m yade_scripts.prepare_rve --particles 400 --seed 1 --out rve/rve_400.yade.bin
    python -m yade_scripts.prepare_rve --dim 3 --particles 1000 --seed 1 --out rve/rve3d_1000.yade.bin
"""
import argparse
import dataclasses
import json
import math
import os
import sys
import time
import tomllib

from multiscale import cases
from yade_scripts import dem, dem3d
from yade_scripts.dem import O, Matrix3, Vector3

# the 3D cloud's largest strain rate while consolidating (1/s; 2D: 0.5): the frictionless cloud's
# compression from 0.38 to about 0.65 solid fraction is most of the steps, and at 0.5 /s a
# 500-sphere cloud took 77,000 steps (docs/rve3d.md compares the two rates' packings)
RATE_3D = 2.0
LOOSE_SOLID_FRACTION_3D = 0.38  # the initial sphere cloud (makeCloud fails to place them above about 0.42)

def validate(params):
    """Return a complete, checked parameter dict (multiscale.cases.Recipe is the one definition
    of names, defaults and ranges); CaseError (a ValueError) names the bad parameter."""
    p = dataclasses.asdict(cases.recipe(params))
    if not rolling(p):
        # the plain recipe's metadata (saved inside the packing too) stays what it was before the
        # option existed, so its packings stay the same in every number
        del p["rolling_stiffness"], p["rolling_friction"]
    if p["dim"] == 2:
        del p["dim"]  # likewise: the 2D metadata stays what it was before the 3D recipe
    else:
        del p["thickness"]  # spheres have none (cases.recipe refuses one given)
    return p


def dim(p):
    """The (validated) recipe p's dimension."""
    return p.get("dim", 2)


def kernel(p):
    """The DEM kernel of the recipe p's packings."""
    return dem3d if dim(p) == 3 else dem


def rolling(p):
    """Whether the (validated) recipe p has rolling resistance."""
    return p.get("rolling_stiffness", 0.0) > 0


def build_cloud(p):
    """A fresh scene with a loose periodic cloud of disks (or spheres) and the RVE engines."""
    from yade import pack

    if dim(p) == 3:
        return build_cloud_3d(p)
    O.reset()
    O.periodic = True
    r_mean = 0.5 * (p["radius_min"] + p["radius_max"])
    fuzz = (p["radius_max"] - p["radius_min"]) / (2 * r_mean)
    mean_sq = (p["radius_max"] ** 3 - p["radius_min"] ** 3) / (3 * (p["radius_max"] - p["radius_min"]))
    side = math.sqrt(p["particles"] * math.pi * mean_sq * 1.9)  # loose: solid fraction ~0.53
    O.materials.append(_material(p, 0.0))
    sp = pack.SpherePack()
    z = 0.5 * p["thickness"]
    n = sp.makeCloud(minCorner=(0, 0, z), maxCorner=(side, side, z), rMean=r_mean, rRelFuzz=fuzz,
                     num=p["particles"], periodic=True, seed=p["seed"])
    if n != p["particles"]:
        raise RuntimeError(f"could place only {n} of {p['particles']} disks in the initial cloud")
    sp.toSimulation()
    O.cell.hSize = Matrix3(side, 0, 0, 0, side, 0, 0, 0, p["thickness"])
    for b in O.bodies:
        b.state.blockedDOFs = "zXY"
        b.state.mass = p["density"] * p["thickness"] * math.pi * b.shape.radius ** 2
        iz = 0.5 * b.state.mass * b.shape.radius ** 2
        b.state.inertia = Vector3(0.5 * iz, 0.5 * iz, iz)
    # the original scripts use the P-wave estimate as it is
    O.dt = p["timestep_factor"] * dem.utils.PWaveTimeStep()


def build_cloud_3d(p):
    """A fresh scene with a loose periodic cloud of spheres (YADE's mass and inertia from the
    density) at LOOSE_SOLID_FRACTION_3D."""
    from yade import pack

    O.reset()
    O.periodic = True
    r_mean = 0.5 * (p["radius_min"] + p["radius_max"])
    fuzz = (p["radius_max"] - p["radius_min"]) / (2 * r_mean)
    mean_cube = (p["radius_max"] ** 4 - p["radius_min"] ** 4) / (4 * (p["radius_max"] - p["radius_min"]))
    side = (p["particles"] * 4.0 / 3.0 * math.pi * mean_cube / LOOSE_SOLID_FRACTION_3D) ** (1.0 / 3.0)
    O.materials.append(_material(p, 0.0))
    sp = pack.SpherePack()
    n = sp.makeCloud(minCorner=(0, 0, 0), maxCorner=(side, side, side), rMean=r_mean, rRelFuzz=fuzz,
                     num=p["particles"], periodic=True, seed=p["seed"])
    if n != p["particles"]:
        raise RuntimeError(f"could place only {n} of {p['particles']} spheres in the initial cloud")
    sp.toSimulation()
    O.cell.hSize = Matrix3(side, 0, 0, 0, side, 0, 0, 0, side)
    O.dt = p["timestep_factor"] * dem.utils.PWaveTimeStep()


def _material(p, friction):
    if rolling(p):
        # no rolling strength while consolidating, as no friction: the moment cap is 0, so the
        # consolidation stays the plain recipe's frictionless one (no moment builds up)
        return dem.rolling_material(p["young"], p["stiffness_ratio"], friction, p["density"],
                                    p["rolling_stiffness"], 0.0)
    return dem.yade.wrapper.FrictMat(young=p["young"], poisson=p["stiffness_ratio"],
                                     frictionAngle=friction, density=p["density"])


def consolidate(p, log=print):
    """Frictionless isotropic consolidation to p['pressure']; returns steps run."""
    d, k = dim(p), kernel(p)
    ctrl = dem.yade.wrapper.PeriTriaxController(
        dynCell=True, goal=Vector3(-p["pressure"], -p["pressure"], -p["pressure"] if d == 3 else 0),
        stressMask=7 if d == 3 else 3, relStressTol=p["consolidation_tolerance"],
        maxUnbalanced=p["unbalanced_tolerance"], maxStrainRate=Vector3(*([RATE_3D] * 3 if d == 3 else [0.5, 0.5, 0.0])),
        label="consolidation")
    O.engines = dem.engines(p["damping"], rolling(p))[:3] + [ctrl] + dem.engines(p["damping"], rolling(p))[3:]
    steps, chunk, t0 = 0, 500, time.time()
    while True:
        dem.run_steps(chunk)
        steps += chunk
        s = k.stress()
        unb = dem.utils.unbalancedForce()
        err = max(abs(s[i] + p["pressure"]) for i in range(d)) / p["pressure"]
        if steps % 10000 == 0:
            log(f"  consolidation step {steps}: sxx={s[0]:.4g} syy={s[1]:.4g} e={k.void_ratio():.4f} "
                f"unbalanced={unb:.3g} ({time.time() - t0:.0f} s)")
        if err < p["consolidation_tolerance"] and unb < p["unbalanced_tolerance"]:
            break
        # a blow-up leaves tension, NaN stresses or a huge unbalanced force; a ratio of NaN alone
        # only says that no contact exists yet (a loose cloud with a small time step)
        if steps > 20000 and (not all(map(math.isfinite, s[:d])) or max(s[:d]) > 0 or unb > 10):
            raise RuntimeError(f"consolidation is numerically unstable at step {steps} (stress {s}, unbalanced "
                               f"{unb:.3g}): the DEM time step {O.dt:.3g} s is too large; lower timestep_factor "
                               f"(now {p['timestep_factor']})")
        if steps >= p["max_consolidation_steps"]:
            raise RuntimeError(f"consolidation did not reach {p['pressure']} Pa within "
                               f"max_consolidation_steps={p['max_consolidation_steps']} (stress {s}, unbalanced {unb:.3g})")
    O.engines = dem.engines(p["damping"], rolling(p))
    return steps


def finalize(p):
    """Switch friction on for the material and every contact; start the RVE at rest."""
    O.materials[0].frictionAngle = p["friction"]
    dem.utils.setContactFriction(p["friction"])
    if rolling(p):
        set_rolling_friction(p["rolling_friction"])
    O.cell.trsf = Matrix3.Identity
    O.cell.velGrad = Matrix3.Zero
    for b in O.bodies:
        b.state.vel = Vector3.Zero
        b.state.angVel = Vector3.Zero
        b.state.refPos = b.state.pos
        b.state.refOri = b.state.ori


def set_rolling_friction(eta_r):
    """Give the material and every contact the rolling strength eta_r: YADE's Ip2 sets a new
    contact's maxRollPl = eta_r min(R1, R2), and the contacts made while consolidating hold 0."""
    O.materials[0].etaRoll = eta_r
    for i in O.interactions:
        if i.isReal:
            i.phys.maxRollPl = eta_r * min(O.bodies[i.id1].shape.radius, O.bodies[i.id2].shape.radius)


def rolling_timestep_factor():
    """Shrink the time step by what the rolling springs cost the spin's stability bound: the
    plain recipe's step is stable with the shear springs' spin stiffness, and the rolling
    stiffness adds 2 kr per contact to it (dem.spin_timestep), so the rolling packing keeps the
    plain one's margin. Returns the factor applied (<= 1)."""
    factor = min(1.0, dem.spin_timestep(rolling=True) / dem.spin_timestep(rolling=False))
    O.dt *= factor
    return factor


def summary(p, steps, seconds):
    k = kernel(p)
    coord, nc = k.coordination()
    s = k.stress()
    return {
        "parameters": p,
        "void_ratio": k.void_ratio(),
        "mean_stress": 0.5 * (s[0] + s[1]) if dim(p) == 2 else (s[0] + s[1] + s[2]) / 3.0,
        "stress_mandel": s.tolist(),
        "coordination": coord,
        "contacts": nc,
        "consolidation_steps": steps,
        "dt": O.dt,
        "seconds": seconds,
        "yade_version": dem.YADE_VERSION,
        "cell_size": [O.cell.hSize[0, 0], O.cell.hSize[1, 1], O.cell.hSize[2, 2]],
    }


def prepare(params, out, log=print):
    """Prepare, save ``out`` and ``out + '.json'`` (metadata); return the metadata."""
    p = validate(params)
    t0 = time.time()
    build_cloud(p)
    steps = consolidate(p, log)
    finalize(p)
    limit = dem.stable_timestep()
    if O.dt > limit:
        raise RuntimeError(f"the DEM time step {O.dt:.3g} s is above the packing's stable limit {limit:.3g} s "
                           f"(sqrt(2) min sqrt(m / sum kn)); lower timestep_factor (now {p['timestep_factor']})")
    spin_factor = rolling_timestep_factor() if rolling(p) else None
    meta = summary(p, steps, time.time() - t0)
    meta["stable_timestep"] = limit
    if spin_factor is not None:
        meta["rolling_timestep_factor"] = spin_factor
        meta["contact_model"] = dem.contact_model()
    O.tags["multiscale_meta"] = json.dumps(meta)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    tmp = out + ".tmp" + os.path.splitext(out)[1]
    O.save(tmp)
    os.replace(tmp, out)
    with open(out + ".json", "w") as f:
        json.dump(meta, f, indent=2)
    return meta


def main(argv=None):
    ap = argparse.ArgumentParser(prog="prepare_rve", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", help="TOML file with RVE parameters (a table [rve] or top-level keys)")
    ap.add_argument("--out", required=True, help="packing file to write (.yade.bin, .yade.gz or .xml)")
    for f in dataclasses.fields(cases.Recipe):
        ap.add_argument("--" + f.name.replace("_", "-"), dest=f.name, type=f.metadata["kind"], default=None,
                        help=f"default {f.default}")
    a = ap.parse_args(argv)
    params = {}
    if a.config:
        with open(a.config, "rb") as f:
            data = tomllib.load(f)
        params.update(data.get("rve", data))
    params.update({f.name: getattr(a, f.name) for f in dataclasses.fields(cases.Recipe)
                   if getattr(a, f.name) is not None})
    try:
        meta = prepare(params, a.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"RVE saved to {a.out}: {meta['parameters']['particles']} {'spheres' if dim(meta['parameters']) == 3 else 'disks'}, e0={meta['void_ratio']:.4f}, "
          f"p0={-meta['mean_stress']:.4g} Pa, coordination={meta['coordination']:.3f}, "
          f"contacts={meta['contacts']}, {meta['consolidation_steps']} steps, {meta['seconds']:.1f} s, YADE {meta['yade_version']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
