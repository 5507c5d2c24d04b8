"""Triaxial compression (the 3D analogue of the biaxial problem): a specimen between a fixed
bottom platen (z = zmin) and a top platen moved down by the axial strain times the initial
height, its lateral surface under the constant confining pressure on the current faces. The
specimen is a generated prism (width x depth x height in nx x ny x nz hexahedra, or each cut
into tetrahedra) or a gmsh mesh (meshes/cylinder.geo) with physical surfaces bottom, top,
lateral. Rough platens hold u_x = u_y = 0 on both; smooth ones leave the platens free in x and
y but for the three rigid-body motions the z platens do not stop: u_x = u_y = 0 at the bottom
centre and u_y = 0 at the bottom vertex on the +x edge of the centre line (a rotation about z).
Records the axial stress (the top platen's resultant normal force / its current area,
compression negative), the lateral stress (the volume mean of (sigma_xx + sigma_yy) / 2) and
the volumetric strain (current volume / initial volume - 1, contraction negative) per step in
triaxial.csv. Load parameter: axial strain (compression positive).
"""
import dataclasses

import numpy as np

from multiscale import cases
from multiscale.cases import CaseError
from multiscale.problems import Problem

# Gauss points of a cell of the generated mesh (fem.gauss.QUADRATURE_DEGREE): 2x2x2 on a
# hexahedron, 4 on a tetrahedron; dolfinx cuts each box cell into 6 tetrahedra
POINTS_PER_CELL = {"hexahedron": 8, "tetrahedron": 4}
CELLS_PER_BOX = {"hexahedron": 1, "tetrahedron": 6}


@dataclasses.dataclass(frozen=True)
class Triaxial:
    """Triaxial compression between platens, lateral pressure held constant; load parameter:
    axial strain (compression positive)."""
    type: str = cases.problem_type("triaxial")
    width: float = cases.real(0.05, lo=0, lo_open=True)   # x
    depth: float = cases.real(0.05, lo=0, lo_open=True)   # y
    height: float = cases.real(0.1, lo=0, lo_open=True)   # z, the axial direction
    nx: int = cases.integer(8, lo=1)
    ny: int = cases.integer(8, lo=1)
    nz: int = cases.integer(16, lo=1)
    cell: str = cases.text("hexahedron", ("hexahedron", "tetrahedron"))  # of the generated prism
    # gmsh .msh (3D) with physical surfaces bottom, top, lateral; when given, the prism's fields are unused
    mesh_file: str = cases.text("", path=True)
    platens: str = cases.text("rough", ("smooth", "rough"))
    confining_pressure: float = cases.real(1e5, lo=0)  # Pa, positive = compression


TABLE = Triaxial


def check(spec):
    if spec.mesh_file == "" and spec.platens == "smooth" and (spec.nx % 2 or spec.ny % 2):
        raise CaseError(f"problem.nx and problem.ny must be even with smooth platens (the bottom-centre "
                        f"vertex is held in x and y), got nx = {spec.nx}, ny = {spec.ny}")


def _vertex_near(x, point, scale):
    return bool(np.any(np.all(np.abs(x - point) < 1e-8 * scale, axis=1)))


class TriaxialProblem(Problem):
    load_name = "axial_strain"
    load_label = "axial strain"
    record_file = "triaxial.csv"
    columns = ("axial_stress", "lateral_stress", "volumetric_strain")
    response = "axial_stress"
    dim = 3

    def mesh(self):
        from multiscale import fem
        s = self.spec
        if s.mesh_file:
            mesh = fem.read_mesh(s.mesh_file, dim=3)  # physical surfaces bottom, top, lateral
        else:
            msh = fem.create_box((s.width, s.depth, s.height), (s.nx, s.ny, s.nz), s.cell)
            tol = 1e-8 * s.height
            mesh = fem.tag_boundary(msh, {"bottom": lambda m: np.abs(m[:, 2]) < tol,
                                          "top": lambda m: np.abs(m[:, 2] - s.height) < tol}, rest="lateral")
        self.initial_volume = fem.volume(mesh.mesh)  # the reference: mesh() builds the mesh as read
        return mesh

    def conditions(self, mesh):
        from multiscale import fem
        x = mesh.mesh.geometry.x
        lo, hi = x.min(axis=0), x.max(axis=0)
        height = float(hi[2] - lo[2])
        dirichlet = [fem.Dirichlet("bottom", 2), fem.Dirichlet("top", 2, rate=-height)]
        if self.spec.platens == "rough":
            dirichlet += [fem.Dirichlet(b, c) for b in ("bottom", "top") for c in (0, 1)]
        else:
            centre = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), float(lo[2]))
            edge = (float(hi[0]), centre[1], centre[2])
            scale = float(np.ptp(x[:, :2], axis=0).max())
            for where, what in ((centre, "centre"), (edge, "+x edge point (x max, y centre)")):
                if not _vertex_near(x, where, scale):
                    raise ValueError(f"smooth platens need a mesh vertex at the bottom {what}, "
                                     f"({', '.join(f'{c:g}' for c in where)}), to stop the rigid-body motions "
                                     f"(use even nx and ny); none found")
            dirichlet += [fem.Dirichlet(centre, 0), fem.Dirichlet(centre, 1), fem.Dirichlet(edge, 1)]
        return dirichlet, [fem.Traction("lateral", self.spec.confining_pressure)]

    def initial_stress(self):
        p = self.spec.confining_pressure
        return (-p, -p, -p, 0.0, 0.0, 0.0)

    def record(self, model, stress, load):
        mean = model.mean_stress(stress)
        return {"axial_stress": model.reaction("top", 2) / model.boundary_length("top"),
                "lateral_stress": float(0.5 * (mean[0] + mean[1])),
                "volumetric_strain": float(model.gauss_weights().sum() / self.initial_volume - 1.0)}

    def describe(self):
        s = self.spec
        shape = s.mesh_file or f"prism {s.width:g} x {s.depth:g} x {s.height:g} m in {s.nx} x {s.ny} x {s.nz} {s.cell}"
        return f"triaxial, {s.platens} platens, confining {s.confining_pressure:g} Pa, {shape}"

    def planned_cells(self):
        s = self.spec
        return None if s.mesh_file else (CELLS_PER_BOX[s.cell] * s.nx * s.ny * s.nz, POINTS_PER_CELL[s.cell])


PROBLEM = TriaxialProblem
