"""YADE-side building blocks shared by the RVE recipe, the worker and the element test.

Everything here runs inside a process that has imported YADE as a library
(never through the ``yade`` launcher, which opens a Python console on TCP 9000
and an XML-RPC server on 21000 in every process).

Conventions: 2D Mandel vectors [xx, yy, sqrt(2)*xy], compression negative,
the out-of-plane axis is z. Disks are YADE spheres with z translation and x/y
rotations blocked; mass and inertia are those of a cylinder of the packing's
thickness, and stresses are divided by the cell volume (area x thickness), as
in Guo & Zhao's original scripts.

This is the 2D kernel (disks). What the worker (yade_scripts.rves) uses of it, and hence what
a 3D kernel (spheres, Mandel vectors of 6) must provide with the same signatures:
``packing_dim`` (the loaded scene's dimension, or ValueError saying why it is not a packing of
the kernel), ``solid_area`` and ``void_ratio(solid)``, ``volume``, ``stress``,
``stress_and_tangent`` (a trial's answer), ``contact_arrays`` and ``tangent_eq1``, ``stable_timestep``,
``apply_strain`` (with ``dem_steps_for``), ``run_steps``, ``unbalanced_force``, ``contact_model``,
``fabric_mandel``, ``coordination`` and ``mean_rotation``; stresses, strains and fabrics are
Mandel vectors of ``multiscale.tensors.mandel_size(dim)`` components.
"""
import contextlib
import glob
import io
import math
import os
import sys

# before numpy: a worker forks, so it must not start OpenBLAS's thread pool
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
import multiscale  # noqa: E402,F401  (before numpy too: it pins OpenBLAS's kernels)

import numpy as np  # noqa: E402

from multiscale.tensors import (SQRT2, largest_component, tensor4_to_mandel, tensor_to_mandel,  # noqa: E402
                                voigt6_to_mandel)

def yade_paths():
    """Candidate folders holding YADE's Python package (Debian's yade-double)."""
    env = os.environ.get("MULTISCALE_YADE_PATH")
    found = [env] if env else []
    found += sorted(glob.glob("/usr/lib/*-linux-gnu/yade-double/py")) + sorted(glob.glob("/usr/lib/yade*/py"))
    return found


def import_yade():
    """Import YADE as a library and return the module."""
    for p in yade_paths():
        if os.path.isdir(os.path.join(p, "yade")) and p not in sys.path:
            sys.path.insert(0, p)
            break
    try:
        # YADE's __init__ prints the Python version on every import: keep stdout clean
        with contextlib.redirect_stdout(io.StringIO()):
            import yade  # noqa: F401
            import yade.utils  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            "cannot import YADE: install Debian's 'yade' package (make setup) or point "
            "MULTISCALE_YADE_PATH at the folder that holds its Python package"
        ) from exc
    return yade


yade = import_yade()
from yade import utils  # noqa: E402
from yade.wrapper import (  # noqa: E402
    Bo1_Sphere_Aabb,
    CohFrictMat,
    ForceResetter,
    Ig2_Sphere_Sphere_ScGeom,
    Ig2_Sphere_Sphere_ScGeom6D,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
    Ip2_FrictMat_FrictMat_FrictPhys,
    Law2_ScGeom6D_CohFrictPhys_CohesionMoment,
    Law2_ScGeom_FrictPhys_CundallStrack,
    NewtonIntegrator,
    Omega,
)
from yade.minieigenHP import Matrix3, Vector3  # noqa: E402

O = Omega()
YADE_VERSION = str(yade.config.version)


def engines(damping, rolling=False):
    """The engine list of every RVE (no boundary controller). rolling: the contacts also carry a
    rolling moment (a packing of rolling_material disks), else the plain Coulomb law."""
    return [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb()], label="collider"),
        _rolling_loop() if rolling else InteractionLoop(
            [Ig2_Sphere_Sphere_ScGeom()],
            [Ip2_FrictMat_FrictMat_FrictPhys()],
            [Law2_ScGeom_FrictPhys_CundallStrack()],
        ),
        NewtonIntegrator(damping=damping, label="newton"),
    ]


def _rolling_loop():
    """YADE's moment law without cohesion: ScGeom6D keeps the relative rotations, the law caps the
    rolling moment at maxRollPl |fn|. always_use_moment_law: a contact of cohesionless disks is
    never 'cohesive', and without it the law would skip its moment; useIncrementalForm: the
    moment is built from relative rotation increments, so a capped (sliding) moment stays capped
    instead of springing back with the total rotation."""
    return InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom6D()],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=True, useIncrementalForm=True)],
    )


def rolling_material(young, poisson, friction, density, alpha_r, eta_r):
    """Disks with rolling resistance and no cohesion. YADE's Ip2 gives each contact a rolling
    stiffness kr = alpha_r ks R1 R2 and a rolling strength maxRollPl = eta_r min(R1, R2) (the
    moment is capped at maxRollPl |fn|)."""
    return CohFrictMat(young=young, poisson=poisson, frictionAngle=friction, density=density, isCohesive=False,
                       momentRotationLaw=True, alphaKr=alpha_r, etaRoll=eta_r)


def contact_model():
    """'rolling' or 'plain': the contact law of the loaded scene, read from its engines.
    ValueError if its disks' material and its law disagree: a packing of rolling_material disks
    stepped with the plain law (or the reverse) would not be the recipe it was made with."""
    laws = [type(f).__name__ for e in O.engines if isinstance(e, InteractionLoop) for f in e.lawDispatcher.functors]
    model = "rolling" if "Law2_ScGeom6D_CohFrictPhys_CohesionMoment" in laws else "plain"
    rolling_disks = any(isinstance(b.material, CohFrictMat) and b.material.momentRotationLaw for b in O.bodies)
    if rolling_disks != (model == "rolling"):
        raise ValueError(f"has {'rolling-resistance' if rolling_disks else 'plain'} disks but the "
                         f"{model} contact law in its engines ({', '.join(laws) or 'none'})")
    return model


def run_steps(n):
    """Run n DEM steps synchronously in this thread.

    O.run(n, True) polls in 40 ms slices, so short runs are driven step by step."""
    step = O.step
    for _ in range(int(n)):
        step()


DIM = 2  # the dimension of this kernel's packings


def packing_dim():
    """The dimension of the loaded scene's packing (2); ValueError if it is not a packing this
    kernel steps: periodic, of disks with the z translation blocked."""
    if len(O.bodies) == 0 or not O.periodic or any("z" not in b.state.blockedDOFs for b in O.bodies):
        raise ValueError("is not a 2D periodic packing of disks (its bodies must have the z translation blocked, "
                         "as yade_scripts.prepare_rve makes them)")
    return DIM


def unbalanced_force():
    """YADE's unbalanced-force ratio of the scene (the quasi-static check)."""
    return utils.unbalancedForce()


def solid_area():
    return sum(math.pi * b.shape.radius ** 2 for b in O.bodies)


def cell_area():
    h = O.cell.hSize
    return abs(h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0])


def void_ratio(solid=None):
    """(cell area - solid area) / solid area; pass the solid area if known (the disks keep their
    radii, and summing them in Python is most of the cost)."""
    a_s = solid_area() if solid is None else solid
    return (cell_area() - a_s) / a_s


def volume():
    return O.cell.volume


def sym_to_mandel(m):
    """YADE Matrix3 (or 3x3 array) -> symmetric 2D Mandel vector."""
    return tensor_to_mandel([[m[0, 0], m[0, 1]], [m[1, 0], m[1, 1]]])


def mandel_to_matrix3(v):
    xy = v[2] / SQRT2
    return Matrix3(v[0], xy, 0.0, xy, v[1], 0.0, 0.0, 0.0, 0.0)


def stress():
    """Love-formula stress of the cell, Mandel (n=3)."""
    return sym_to_mandel(utils.getStress())


def stress_and_tangent_yade():
    """YADE's utils.getStressAndTangent converted to Mandel (stress (3,), tangent (3,3))."""
    s, t = utils.getStressAndTangent(volume(), True)
    return sym_to_mandel(s), voigt6_to_mandel(t, dim=DIM)


def stress_and_tangent():
    """A trial's answer: the Love stress and YADE's tangent, which in 2D is eq. (1) once the
    contacts carry shear (tests/test_rve_tangent.py). The 3D kernel answers with eq. (1) itself:
    YADE's 3D tangent keeps k_t along the shear force only (yade_scripts.dem3d)."""
    return stress_and_tangent_yade()


def contact_arrays():
    """Arrays of the real contacts: normal (m,2), branch (m,2), kn (m,), kt (m,), fn (m,), ft (m,2),
    tan_phi (m,): the Coulomb limit |ft| <= fn tan_phi."""
    h = O.cell.hSize
    normals, branches, kn, kt, fn, ft, tan_phi = [], [], [], [], [], [], []
    for i in O.interactions:
        if not i.isReal:
            continue
        b1, b2 = O.bodies[i.id1], O.bodies[i.id2]
        shift = h * Vector3(*i.cellDist)
        d = b2.state.pos + shift - b1.state.pos
        n = i.geom.normal
        normals.append((n[0], n[1]))
        branches.append((d[0], d[1]))
        kn.append(i.phys.kn)
        kt.append(i.phys.ks)
        fn.append(i.phys.normalForce.dot(n))
        ft.append((i.phys.shearForce[0], i.phys.shearForce[1]))
        tan_phi.append(i.phys.tangensOfFrictionAngle)
    m = len(kn)
    return {
        "normal": np.array(normals).reshape(m, 2),
        "branch": np.array(branches).reshape(m, 2),
        "kn": np.array(kn),
        "kt": np.array(kt),
        "fn": np.array(fn),
        "ft": np.array(ft).reshape(m, 2),
        "tan_phi": np.array(tan_phi),
    }


def tangent_eq1(c, vol):
    """Eq. (1) of the paper (Kruyt & Rothenburg) from contact arrays, in Mandel.

    D_ijkl = 1/V sum(kn n_i d_j n_k d_l + kt t_i d_j t_k d_l), symmetrized in (ij)
    and (kl) because it acts on and returns symmetric tensors.

    For rolling contacts (rolling_material) it omits the rolling stiffness kr and the moment
    cap, as YADE's getStressAndTangent does: both act on the disks' rotations, which a
    macroscopic strain does not prescribe, and the Love stress holds no contact moment; the
    tangent is that of the contact forces alone, as for plain disks."""
    n, d = c["normal"], c["branch"]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    D = (np.einsum("c,ci,cj,ck,cl->ijkl", c["kn"], n, d, n, d)
         + np.einsum("c,ci,cj,ck,cl->ijkl", c["kt"], t, d, t, d)) / vol
    D = 0.25 * (D + D.transpose(1, 0, 2, 3) + D.transpose(0, 1, 3, 2) + D.transpose(1, 0, 3, 2))
    return tensor4_to_mandel(D)


def fabric_mandel():
    """Contact-normal fabric tensor (2D: trace 1) as Mandel, from YADE's C++ loop."""
    if O.interactions.countReal() == 0:
        return np.array([0.5, 0.5, 0.0])
    return sym_to_mandel(utils.fabricTensor(splitTensor=False)[0])


def coordination():
    """Mechanical coordination number 2*Nc/Np of the cell."""
    nc = O.interactions.countReal()
    return 2.0 * nc / max(len(O.bodies), 1), nc


def mean_rotation():
    """Mean absolute particle rotation about z (rad) since the reference state: the
    RVE sees a symmetric strain only, so the signed mean stays near zero, while the
    magnitude marks the rolling in a shear band. (State.rot() is the rotation vector
    since the reference orientation; disks turn about z only.)"""
    if len(O.bodies) == 0:
        return 0.0
    angle = np.array([b.state.rot()[2] for b in O.bodies])
    return float(np.mean(np.abs((angle + math.pi) % (2 * math.pi) - math.pi)))


def stable_timestep():
    """A time step below which central-difference integration of the packing is stable:
    Gershgorin's bound on the largest eigenvalue of M^-1 K gives
    dt <= sqrt(2) * min_i sqrt(m_i / sum_c kn) (translations; conservative)."""
    stiff = np.zeros(len(O.bodies))
    for i in O.interactions:
        if i.isReal:
            stiff[i.id1] += i.phys.kn
            stiff[i.id2] += i.phys.kn
    mass = np.array([b.state.mass for b in O.bodies])
    loaded = stiff > 0
    if not loaded.any():
        return math.inf
    return math.sqrt(2.0) * float(np.min(np.sqrt(mass[loaded] / stiff[loaded])))


def spin_timestep(rolling=True):
    """Gershgorin's bound on the disks' spin rows of M^-1 K, the rotational counterpart of
    stable_timestep: a contact adds ks R_i (R_i + R_j) (the shear spring's lever arms) and, with
    ``rolling``, 2 kr (the rolling spring) to disk i's row; dt <= 2 min_i sqrt(I_i / row_i).
    Without kr it is already below the plain recipe's time step, which runs stably: the bound
    is conservative, so only its ratio with and without kr is used (prepare_rve)."""
    row = np.zeros(len(O.bodies))
    for i in O.interactions:
        if i.isReal:
            r1, r2 = O.bodies[i.id1].shape.radius, O.bodies[i.id2].shape.radius
            kr = getattr(i.phys, "kr", 0.0) if rolling else 0.0
            row[i.id1] += i.phys.ks * r1 * (r1 + r2) + 2 * kr
            row[i.id2] += i.phys.ks * r2 * (r1 + r2) + 2 * kr
    inertia = np.array([b.state.inertia[2] for b in O.bodies])
    loaded = row > 0
    if not loaded.any():
        return math.inf
    return 2.0 * float(np.min(np.sqrt(inertia[loaded] / row[loaded])))


def dem_steps_for(dstrain, k, min_steps):
    """n = max(min_steps, ceil(k * max|de|)) with de the tensor components."""
    return max(int(min_steps), int(math.ceil(k * float(largest_component(dstrain)))))


def apply_strain(dstrain, k, min_steps, steps=None, to_matrix=None):
    """Deform the periodic cell homogeneously by the Mandel strain increment over n steps
    (``steps``, or dem_steps_for), then take one step at rest. Returns the steps taken.
    to_matrix: the Mandel vector's Matrix3 (default this 2D kernel's; the 3D kernel passes its own).

    Contact forces are computed from the positions of the step before, so right after n
    strained steps the stress has seen only (n-1)/n of the increment (half, for a 2-step
    Newton correction); the step at rest, with the velocity gradient back to zero, brings in
    the last part."""
    n = dem_steps_for(dstrain, k, min_steps) if steps is None else int(steps)
    O.cell.velGrad = (to_matrix or mandel_to_matrix3)(np.asarray(dstrain) / (n * O.dt))
    run_steps(n)
    O.cell.velGrad = Matrix3.Zero
    run_steps(1)
    return n + 1
