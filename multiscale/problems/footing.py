"""A rigid strip footing pushed into a plane-strain layer of soil (the original Escript + YADE
code's footing, after Prandtl). The mesh models the half x >= 0 of a symmetric layer
(meshes/footing.geo): the footing is the boundary 'footing' on the surface at x in [0, B/2],
'surface' is the rest of the top (under the surcharge q, which is also the initial isotropic
stress), 'symmetry' is x = 0 (u_x = 0), 'side' the far side (u_x = 0), 'base' the bottom
(u_y = 0). The footing moves down by settlement_ratio x B, with u_x = 0 under it when it is
rough. Records the settlement, the footing load per unit length of the whole footing and the
bearing pressure (load / B), both positive downward.
Load parameter: settlement / footing width.
"""
import numpy as np

from multiscale import fem
from multiscale.problems import Problem

BOUNDARIES = ("footing", "surface", "symmetry", "side", "base")


class Footing(Problem):
    load_name = "settlement_ratio"
    record_file = "footing.csv"
    columns = ("settlement", "load_per_length", "bearing_pressure")

    def mesh(self):
        return fem.read_mesh(self.spec.mesh_file)

    def conditions(self, mesh):
        pts = fem.boundary_points(mesh, "footing") if "footing" in mesh.names else np.zeros((0, 2))
        if len(pts) < 2:
            raise ValueError(f"{mesh.source}: the boundary 'footing' (physical group) is missing or empty")
        self.width = 2.0 * float(pts[:, 0].max() - pts[:, 0].min())  # the mesh holds half of it
        dirichlet = [fem.Dirichlet("footing", 1, rate=-self.width), fem.Dirichlet("symmetry", 0),
                     fem.Dirichlet("side", 0), fem.Dirichlet("base", 1)]
        if self.spec.interface == "rough":
            dirichlet.append(fem.Dirichlet("footing", 0))
        return dirichlet, [fem.Traction("surface", self.spec.surcharge)]

    def initial_stress(self):
        q = self.spec.surcharge
        return (-q, -q, 0.0)

    def record(self, model, stress, load):
        force = -2.0 * model.reaction("footing", 1)
        return {"settlement": load * self.width, "load_per_length": force, "bearing_pressure": force / self.width}

    def describe(self):
        s = self.spec
        return f"strip footing B = {self.width:g} m ({s.interface}), surcharge {s.surcharge:g} Pa"


PROBLEM = Footing
