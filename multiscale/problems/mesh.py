"""Any plane-strain body from a gmsh mesh, with its boundary conditions in the case file:
[[problem.displacement]] tables hold or move a named boundary's x or y displacement by
rate x the load parameter, [[problem.pressure]] tables put value + rate x load on one, and
problem.free lists the boundaries left traction-free. Records, for every moved boundary, the
force the body exerts on it in the moved direction (N per unit thickness).
Load parameter: 'load' (whatever the rates make of it).
"""
from multiscale import fem
from multiscale.problems import Problem

COMPONENTS = {"x": 0, "y": 1}


class MeshProblem(Problem):
    def __init__(self, spec):
        super().__init__(spec)
        self.free = spec.free
        self.moved = [d for d in spec.displacement if d.rate != 0.0]
        self.columns = tuple(f"force_{d.boundary}_{d.component}" for d in self.moved)
        self.response = self.columns[0] if self.columns else None

    def mesh(self):
        return fem.read_mesh(self.spec.mesh_file)

    def conditions(self, mesh):
        s = self.spec
        return ([fem.Dirichlet(d.boundary, COMPONENTS[d.component], rate=d.rate) for d in s.displacement],
                [fem.Traction(p.boundary, p.value, rate=p.rate) for p in s.pressure])

    def initial_stress(self):
        p = self.spec.initial_pressure
        return (-p, -p, 0.0)

    def record(self, model, stress, load):
        return {f"force_{d.boundary}_{d.component}": model.reaction(d.boundary, COMPONENTS[d.component])
                for d in self.moved}

    def describe(self):
        return f"mesh problem ({self.spec.mesh_file})"


PROBLEM = MeshProblem
