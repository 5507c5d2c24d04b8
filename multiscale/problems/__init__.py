"""Boundary-value problems: what a case's [problem] table describes, and the one registry.

A problem module declares its scene whole:
  TABLE      its [problem] parameter table, a frozen dataclass written with ``cases``' field
             helpers (``type = cases.problem_type(name)`` first); cases.py validates it as it
             does every section
  check      check(spec): the rules that tie the table's fields together (a CaseError naming
             the key), run by cases.py after the table is read
  PROBLEM    its Problem subclass (below): mesh, conditions, initial stress, records, sizes and
             the hooks its figures need
A problem knows its mesh (generated, or a gmsh file whose physical groups name the
boundaries), what each named boundary does (``fem.Dirichlet`` and ``fem.Traction``, linear in
the load parameter that the [loading] section steps), the initial stress that is in
equilibrium with them, and what it records per converged step. The solver drives any
problem through this interface; the FEM and the material know nothing of it. dolfinx loads
when a scene is built (mesh, conditions), not when a case is validated.
"""
import abc
import importlib

# type -> module; a new scene adds its line here
PROBLEMS = {"biaxial": "multiscale.problems.biaxial", "footing": "multiscale.problems.footing",
            "mesh": "multiscale.problems.mesh", "oedometer": "multiscale.problems.oedometer",
            "triaxial": "multiscale.problems.triaxial"}


class Problem(abc.ABC):
    """One boundary-value problem, built from the case's [problem] table."""
    load_name = "load"   # record column of the load parameter
    load_label = "load"  # the load parameter in words, for a figure's axis
    record_file = "steps.csv"
    columns = ()         # this problem's record columns, after the load parameter
    free = ()            # named boundaries left traction-free on purpose
    response = None      # the record column of the resultant a softening sheds (newton.refine_drop)
    dim = 2              # of its meshes (the memory check's FEM cost per cell)

    def __init__(self, spec):
        self.spec = spec

    @abc.abstractmethod
    def mesh(self):
        """The fem.Mesh (named boundaries)."""

    @abc.abstractmethod
    def conditions(self, mesh):
        """(list of fem.Dirichlet, list of fem.Traction) on the mesh's named boundaries."""

    @abc.abstractmethod
    def initial_stress(self):
        """The Mandel stress every Gauss point starts from, in equilibrium with the loads."""

    def initial_stress_at(self, points):
        """The Mandel stress the Gauss points at ``points`` (n, dim) start from: (m,), one for all
        (the uniform initial_stress), or (n, m) where it varies with position (a geostatic start)."""
        return self.initial_stress()

    def body_force(self):
        """The body force per unit current volume, (dim,) N/m^3, or None: a weightless body (the
        residual then has no body-force term at all)."""
        return None

    @abc.abstractmethod
    def record(self, model, stress, load):
        """This problem's columns for the converged step (model moved, Gauss data set)."""

    def describe(self):
        """One line for the log."""
        return f"{self.spec.type} problem"

    def use_material(self, material, packings):
        """What the scene takes from the case's [material] table before its model is built
        (material: that table; packings(): the distinct packing files of its Gauss points); by
        default nothing."""

    # ---- sizes: what run.py's memory check and the analysis need before or without a model
    def planned_cells(self):
        """(cells, Gauss points per cell) known before the mesh is made, or None (a mesh file:
        the check then waits for the mesh)."""
        return None

    def element_size(self):
        """The element size (m) the shear-band analysis bins by, or None where the problem has
        no band analysis."""
        return None

    # ---- figure hooks
    def curve(self, rec):
        """(load parameter, response) arrays of a record (the record file read by column) for the
        load curve a figure draws; the response compression-positive, as figures show it."""
        return rec[self.load_name], -rec[self.response]


def names():
    """The problem types, in registry order."""
    return tuple(PROBLEMS)


def module(kind):
    return importlib.import_module(PROBLEMS[kind])


def table(kind):
    """The [problem] parameter table (a dataclass) of a problem type."""
    return module(kind).TABLE


def check(spec):
    """The problem's own cross-checks of its table (a CaseError naming the key)."""
    module(spec.type).check(spec)


def build(spec):
    """The Problem of a case's [problem] table."""
    return module(spec.type).PROBLEM(spec)

