"""The 3D DEM kernel (spheres): the functions of yade_scripts.dem, with the same signatures, for
a periodic packing of free spheres (yade_scripts.prepare_rve with dim = 3).

Conventions: 3D Mandel vectors [xx, yy, zz, sqrt2 yz, sqrt2 xz, sqrt2 xy] (multiscale.tensors),
compression negative; the spheres' mass and inertia are YADE's own (a sphere of the material's
density), and stresses are divided by the cell volume. What does not depend on the dimension
(the engines, the contact law check, stepping, the unbalanced force, the time-step bound and
the step count of an increment) is the 2D kernel's, imported from there.
"""
import math

import numpy as np

from multiscale.tensors import mandel_to_tensor, tensor4_to_mandel, tensor_to_mandel, voigt6_to_mandel
from yade_scripts import dem
from yade_scripts.dem import (O, YADE_VERSION, Matrix3, Vector3, contact_model, dem_steps_for,  # noqa: F401
                              engines, run_steps, stable_timestep, unbalanced_force, utils)

DIM = 3  # the dimension of this kernel's packings


def packing_dim():
    """The dimension of the loaded scene's packing (3); ValueError if it is not a packing this
    kernel steps: periodic, of spheres free to move in all three directions."""
    if len(O.bodies) == 0 or not O.periodic or any(b.state.blockedDOFs for b in O.bodies):
        raise ValueError("is not a periodic packing of disks (2D: every body's z translation blocked) or of "
                         "spheres (3D: no degree of freedom blocked), as yade_scripts.prepare_rve makes them")
    return DIM


def solid_area():
    """The spheres' solid volume (the name is the 2D kernel's: the worker calls both alike)."""
    return sum(4.0 / 3.0 * math.pi * b.shape.radius ** 3 for b in O.bodies)


def void_ratio(solid=None):
    """(cell volume - solid volume) / solid volume; pass the solid volume if known."""
    v_s = solid_area() if solid is None else solid
    return (volume() - v_s) / v_s


def volume():
    return O.cell.volume


def sym_to_mandel(m):
    """YADE Matrix3 (or 3x3 array) -> symmetric 3D Mandel vector."""
    return tensor_to_mandel([[m[i, j] for j in range(3)] for i in range(3)])


def mandel_to_matrix3(v):
    t = mandel_to_tensor(np.asarray(v, dtype=float))
    return Matrix3(*t.ravel().tolist())


def stress():
    """Love-formula stress of the cell, Mandel (n=6)."""
    return sym_to_mandel(utils.getStress())


def stress_and_tangent_yade():
    """YADE's utils.getStressAndTangent converted to Mandel (stress (6,), tangent (6,6)). In 3D
    its tangential term is k_t t (x) t with t the unit shear force, not eq. (1)'s
    k_t (delta - n (x) n): a contact's stiffness across its shear force is missing (and, as in
    2D, all of k_t where a contact carries no shear force). So the worker answers with
    stress_and_tangent; this is kept for comparison (tests/test_dem3d.py)."""
    s, t = utils.getStressAndTangent(volume(), True)
    return sym_to_mandel(s), voigt6_to_mandel(t, dim=DIM)


def stress_and_tangent():
    """A trial's answer: the Love stress (YADE's C++ loop) and eq. (1) in 3D (tangent_eq1)."""
    return stress(), tangent_eq1(contact_arrays(), volume())


def contact_arrays():
    """Arrays of the real contacts: normal (m,3), branch (m,3), kn (m,), kt (m,), fn (m,),
    ft (m,3), tan_phi (m,): the Coulomb limit |ft| <= fn tan_phi."""
    h, bodies = O.cell.hSize, O.bodies
    rows = []
    for i in O.interactions:
        if not i.isReal:
            continue
        # components by index: unpacking a YADE vector (*v) costs more than the rest of the loop
        # (it runs until an IndexError), and this loop runs once a trial for each RVE
        c = i.cellDist
        d = bodies[i.id2].state.pos + h * Vector3(c[0], c[1], c[2]) - bodies[i.id1].state.pos
        n, p = i.geom.normal, i.phys
        f = p.shearForce
        rows.append((n[0], n[1], n[2], d[0], d[1], d[2], p.kn, p.ks, p.normalForce.dot(n), f[0], f[1], f[2],
                     p.tangensOfFrictionAngle))
    a = np.array(rows, dtype=float).reshape(len(rows), 13)
    return {"normal": a[:, 0:3], "branch": a[:, 3:6], "kn": a[:, 6], "kt": a[:, 7], "fn": a[:, 8],
            "ft": a[:, 9:12], "tan_phi": a[:, 12]}


def tangent_eq1(c, vol):
    """Eq. (1) of the paper (Kruyt & Rothenburg) in 3D, from contact arrays, in Mandel (6x6).

    D_ijkl = 1/V sum(kn n_i d_j n_k d_l + kt (delta_ik - n_i n_k) d_j d_l), symmetrized in (ij)
    and (kl): the tangential spring acts on the whole tangent plane, whose projector is
    delta - n (x) n (in 2D that is t (x) t, the 2D kernel's form). Rolling contacts: as in 2D,
    the rolling stiffness acts on rotations only and is left out."""
    n, d = c["normal"], c["branch"]
    proj = np.eye(3)[None] - np.einsum("ci,ck->cik", n, n)
    D = (np.einsum("c,ci,cj,ck,cl->ijkl", c["kn"], n, d, n, d)
         + np.einsum("c,cik,cj,cl->ijkl", c["kt"], proj, d, d)) / vol
    D = 0.25 * (D + D.transpose(1, 0, 2, 3) + D.transpose(0, 1, 3, 2) + D.transpose(1, 0, 3, 2))
    return tensor4_to_mandel(D)


def fabric_mandel():
    """Contact-normal fabric tensor (trace 1) as Mandel, from YADE's C++ loop."""
    if O.interactions.countReal() == 0:
        return np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]) / 3.0
    return sym_to_mandel(utils.fabricTensor(splitTensor=False)[0])


def coordination():
    """Mechanical coordination number 2*Nc/Np of the cell."""
    nc = O.interactions.countReal()
    return 2.0 * nc / max(len(O.bodies), 1), nc


def mean_rotation():
    """Mean rotation angle of the spheres (rad) since the reference state: the norm of each
    State.rot() (axis x angle), averaged; the 3D counterpart of the disks' mean |rotation|."""
    if len(O.bodies) == 0:
        return 0.0
    return float(np.mean([b.state.rot().norm() for b in O.bodies]))


def apply_strain(dstrain, k, min_steps, steps=None):
    """Deform the periodic cell homogeneously by the Mandel strain increment over n steps
    (``steps``, or dem_steps_for), then take one step at rest (why: yade_scripts.dem.apply_strain).
    Returns the steps taken."""
    return dem.apply_strain(dstrain, k, min_steps, steps, to_matrix=mandel_to_matrix3)
