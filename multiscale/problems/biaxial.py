"""Plane-strain biaxial compression (Guo & Zhao, section 3): a rectangle between a fixed
bottom platen and a top platen moved down by the axial strain times the initial height,
the lateral sides under the constant confining pressure. Smooth platens fix u_x at the
bottom centre only; rough platens fix u_x on both. Records the platen stress (resultant
normal force / current platen length, compression negative) and the mean lateral stress.
Load parameter: axial strain (compression positive).
"""
import numpy as np

from multiscale import fem
from multiscale.problems import Problem


class Biaxial(Problem):
    load_name = "axial_strain"
    record_file = "platen.csv"
    columns = ("platen_stress", "lateral_stress")
    response = "platen_stress"

    def mesh(self):
        s = self.spec
        if s.mesh_file:
            return fem.read_mesh(s.mesh_file)  # physical groups bottom, top, lateral
        msh = fem.create_rectangle(s.width, s.height, s.nx, s.ny)
        tol = 1e-8 * s.height
        return fem.tag_boundary(msh, {"bottom": lambda m: np.abs(m[:, 1]) < tol,
                                      "top": lambda m: np.abs(m[:, 1] - s.height) < tol}, rest="lateral")

    def conditions(self, mesh):
        x = mesh.mesh.geometry.x
        xmin, xmax = float(x[:, 0].min()), float(x[:, 0].max())
        ymin, ymax = float(x[:, 1].min()), float(x[:, 1].max())
        height = ymax - ymin
        dirichlet = [fem.Dirichlet("bottom", 1), fem.Dirichlet("top", 1, rate=-height)]
        if self.spec.platens == "rough":
            dirichlet += [fem.Dirichlet("bottom", 0), fem.Dirichlet("top", 0)]
        else:
            centre = (0.5 * (xmin + xmax), ymin)
            if not np.any(np.all(np.abs(x[:, :2] - centre) < 1e-8 * (xmax - xmin), axis=1)):
                raise ValueError("smooth platens need a mesh node at the bottom centre to fix u_x "
                                 "(use an even nx); none found")
            dirichlet.append(fem.Dirichlet(centre, 0))
        return dirichlet, [fem.Traction("lateral", self.spec.confining_pressure)]

    def initial_stress(self):
        p = self.spec.confining_pressure
        return (-p, -p, 0.0)

    def record(self, model, stress, load):
        return {"platen_stress": model.reaction("top", 1) / model.boundary_length("top"),
                "lateral_stress": float(model.mean_stress(stress)[0])}

    def describe(self):
        s = self.spec
        return f"biaxial, {s.platens} platens, confining {s.confining_pressure:g} Pa"


PROBLEM = Biaxial
