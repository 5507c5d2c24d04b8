"""The 3D closed forms the FEM is checked against, for tests/test_fem3d.py, tests/test_triaxial.py and
the benches bench/lame_sphere.py, bench/triaxial_elastic.py:

- Lame's thick-walled sphere under inner pressure, and our solve of an octant of the shell
  (meshes/sphere_shell.geo, gmsh's OpenCASCADE kernel: a real spherical shell, symmetry planes x0,
  y0, z0) in P2 tetrahedra, their second-order nodes on the spheres (order 2) or a straight-sided
  geometry (order 1);
- the linear-elastic triaxial specimen between smooth platens: homogeneous, step by step on the
  updated geometry; and the bounds of rough platens' apparent modulus.
"""
import os

import numpy as np

from multiscale import cases, fem, solver
from multiscale.material import LinearElastic

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHELL = os.path.join(ROOT, "meshes", "sphere_shell.geo")
E, NU, P, A, B = 1e8, 0.3, 1e5, 1.0, 2.0  # Young, Poisson, inner pressure, inner and outer radius
EXACT = cases.Newton(residual_rtol=1e-10, displacement_rtol=1e-10, max_iterations=5)


def lame_sphere(x):
    """Lame's u of a sphere a < r < b under inner pressure P, the outer surface free: u_r = c1 r +
    c2 / r^2 with sigma_rr(a) = -P, sigma_rr(b) = 0; x (3, n) -> (3, n)."""
    lam, mu = E * NU / ((1 + NU) * (1 - 2 * NU)), E / (2 * (1 + NU))
    c1 = P * A ** 3 / ((3 * lam + 2 * mu) * (B ** 3 - A ** 3))
    c2 = P * A ** 3 * B ** 3 / (4 * mu * (B ** 3 - A ** 3))
    r = np.sqrt((x ** 2).sum(axis=0))
    return (c1 * r + c2 / r ** 2) * x / r


def shell_mesh(directory, h, order=2):
    """The octant meshed at element size h, geometry of the given order, read back."""
    path = fem.make_msh(SHELL, os.path.join(directory, f"shell_{h:g}_{order}.msh"), {"h": h, "order": order})
    return fem.read_mesh(str(path), dim=3)


def shell_error(directory, h, order=2):
    """{h (gmsh's size), size (mean cell size (V / cells)^(1/3)), cells, error (relative L2 of u)}
    of the octant under the pressure P."""
    mesh = shell_mesh(directory, h, order)
    model = fem.Model(mesh, [fem.Dirichlet("x0", 0), fem.Dirichlet("y0", 1), fem.Dirichlet("z0", 2)],
                      [fem.Traction("inner", 0.0, rate=P)], free=("outer",))
    result = solver.newton_step(model, LinearElastic(model.n_points, E, NU, dim=3), 1.0, EXACT, load=0.0)
    if not result.converged:
        raise RuntimeError(f"the elastic shell did not converge at h = {h}: {result.reason}")
    err, norm = fem.l2_error(model.du, lame_sphere)
    return {"h": h, "size": (fem.volume(model.mesh) / model.n_cells) ** (1 / 3), "cells": model.n_cells,
            "error": err / norm}


def rates(rows):
    """Observed orders log(e_i / e_i+1) / log(size_i / size_i+1) of successive rows."""
    return [float(np.log(a["error"] / b["error"]) / np.log(a["size"] / b["size"])) for a, b in zip(rows, rows[1:])]


def fitted_rate(rows):
    """The least-squares slope of log(error) against log(size)."""
    return float(np.polyfit(np.log([r["size"] for r in rows]), np.log([r["error"] for r in rows]), 1)[0])


def triaxial_smooth(steps, young, poisson, pressure, increment):
    """(axial stress, volumetric strain) after each step of a prismatic specimen between smooth
    platens, the top moved by increment x the initial height H0 a step: step k shortens the current
    height H0 (1 - (k-1) h) by H0 h, a strain de_k = -h / (1 - (k-1) h), under a uniaxial stress
    increment (the lateral stress held at -p): sigma_z += E de_k, each lateral side by -nu de_k."""
    de = -increment / (1 - increment * np.arange(steps))
    return -pressure + young * np.cumsum(de), np.cumprod((1 + de) * (1 - poisson * de) ** 2) - 1


def moduli(young, poisson):
    """(uniaxial E, oedometric M = E (1 - nu) / ((1 + nu) (1 - 2 nu)), Lame's lambda): the bounds of
    rough platens' apparent modulus (free ends, every section held) and of their lateral stress."""
    lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
    return young, young * (1 - poisson) / ((1 + poisson) * (1 - 2 * poisson)), lam
