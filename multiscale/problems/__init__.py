"""Boundary-value problems: what a case's [problem] table describes.

A problem knows its mesh (generated, or a gmsh file whose physical groups name the
boundaries), what each named boundary does (``fem.Dirichlet`` and ``fem.Traction``, linear in
the load parameter that the [loading] section steps), the initial stress that is in
equilibrium with them, and what it records per converged step. The solver drives any
problem through this interface; the FEM and the material know nothing of it.
"""
import abc
import importlib


class Problem(abc.ABC):
    """One boundary-value problem, built from the case's [problem] dataclass."""
    load_name = "load"   # record column of the load parameter
    record_file = "steps.csv"
    columns = ()         # this problem's record columns, after the load parameter
    free = ()            # named boundaries left traction-free on purpose
    response = None      # the record column of the resultant a softening sheds (newton.refine_drop)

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
        """The Mandel stress (3,) every Gauss point starts from, in equilibrium with the loads."""

    @abc.abstractmethod
    def record(self, model, stress, load):
        """This problem's columns for the converged step (model moved, Gauss data set)."""

    def describe(self):
        """One line for the log."""
        return f"{self.spec.type} problem"


PROBLEMS = {"biaxial": "multiscale.problems.biaxial", "footing": "multiscale.problems.footing",
            "mesh": "multiscale.problems.mesh"}


def build(spec):
    """The Problem of a case's [problem] table."""
    return importlib.import_module(PROBLEMS[spec.type]).PROBLEM(spec)
