"""Start-up of PETSc and every call whose spelling depends on the dolfinx version.

The package imports this module first: it isolates the MPI singleton and initialises petsc4py
before dolfinx loads. Everything else in multiscale.fem calls dolfinx through the small
functions here where the spelling differs (tested on dolfinx 0.5.2 here and on 0.9.0 by
make test-debian13): 0.5 (Debian 12) spells spaces, elements and Expression.eval the old way;
from 0.8 on (Debian 13 has 0.9) the basix.ufl / functionspace / eval(mesh, cells) way.
"""
import numpy as np

from multiscale import mpi  # noqa: E402

mpi.isolate_singleton()  # before MPI_Init (petsc4py.init below)

import petsc4py  # noqa: E402
from mpi4py import MPI  # noqa: E402

# PETSc's own signal handlers would turn a SIGPIPE from a dead RVE worker's socket,
# or a Ctrl-C, into an MPI_Abort: Python's handling (exceptions, clean shutdown) must win.
# The FEM is rank 0's alone (multiscale.mpi): PETSc's world is this process, else its start-up
# would wait in a collective call for ranks that serve RVE workers
petsc4py.init(["multiscale", "-no_signal_handler"], comm=MPI.COMM_SELF)

import basix  # noqa: E402
import dolfinx  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402
import ufl  # noqa: E402
from dolfinx import fem  # noqa: E402

DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])
LEGACY = DOLFINX_VERSION < (0, 8)


def serendipity_space(msh, degree, dim):
    """Vector serendipity space of the given degree with dim components."""
    if LEGACY:
        return fem.FunctionSpace(msh, ufl.VectorElement("S", msh.ufl_cell(), degree))
    import basix.ufl
    el = basix.ufl.element(basix.ElementFamily.serendipity, msh.basix_cell(), degree,
                           basix.LagrangeVariant.legendre, basix.DPCVariant.legendre, shape=(dim,))
    return fem.functionspace(msh, el)


def lagrange_space(msh, degree, shape=None, family="Lagrange"):
    """Scalar (shape None) or vector (shape (d,)) Lagrange-family space."""
    if LEGACY:
        if shape is None:
            return fem.FunctionSpace(msh, (family, degree))
        return fem.VectorFunctionSpace(msh, (family, degree), dim=shape[0])
    return fem.functionspace(msh, (family, degree) if shape is None else (family, degree, shape))


def quadrature_space(msh, shape, degree):
    """Quadrature space of the given value shape ((m,) or (m, m)) at the default rule of degree."""
    if LEGACY:
        cell = msh.ufl_cell()
        if len(shape) == 1:
            el = ufl.VectorElement("Quadrature", cell, degree=degree, dim=shape[0], quad_scheme="default")
        else:
            el = ufl.TensorElement("Quadrature", cell, degree=degree, shape=shape, quad_scheme="default")
        return fem.FunctionSpace(msh, el)
    import basix.ufl
    el = basix.ufl.quadrature_element(msh.topology.cell_name(), value_shape=shape, degree=degree)
    return fem.functionspace(msh, el)


def dx_metadata(degree):
    """The dx measure's metadata that selects the quadrature spaces' rule."""
    if LEGACY:
        return {"quadrature_degree": degree, "quadrature_scheme": "default"}
    return {"quadrature_degree": degree}


def quadrature(cell_name, degree):
    """basix's default rule of the degree on the reference cell: (points (k, d), weights (k,))."""
    return basix.make_quadrature(getattr(basix.CellType, cell_name), degree)


def reference_vertices(cell_name):
    """Vertices of the reference cell in the degree-1 geometry dofmap's order."""
    return basix.geometry(getattr(basix.CellType, cell_name))


def geometry_degree(msh):
    """The degree of the mesh's coordinate element (1: straight-sided cells)."""
    return int(msh.geometry.cmap.degree)


def reference_nodes(cell_name, degree):
    """The geometry nodes of the reference cell in the geometry dofmap's order: the vertices for
    degree 1, else the equispaced Lagrange points of the degree (gmsh's higher-order nodes)."""
    if degree == 1:
        return reference_vertices(cell_name)
    return basix.create_element(basix.ElementFamily.P, getattr(basix.CellType, cell_name), degree,
                                basix.LagrangeVariant.equispaced).points


def eval_expression(expr, msh, cells):
    """Expression values as (n_cells * n_points, value_size), cell-major, point-minor."""
    vals = expr.eval(cells) if LEGACY else expr.eval(msh, cells)
    return np.asarray(vals).reshape(len(cells) * expr.X().shape[0], -1)


def dofmap_array(dofmap):
    """Cell -> dofs as a 2D array (0.5 gives an AdjacencyList)."""
    lst = dofmap.list
    if hasattr(lst, "array") and not isinstance(lst, np.ndarray):
        return np.asarray(lst.array).reshape(lst.num_nodes, -1)
    return np.asarray(lst)


def geometry_dofmap(msh):
    """Cell -> geometry nodes as a 2D array."""
    dm = msh.geometry.dofmap
    if hasattr(dm, "array") and not isinstance(dm, np.ndarray):
        return np.asarray(dm.array).reshape(dm.num_nodes, -1)
    return np.asarray(dm)


def petsc_vec(f):
    """The PETSc vector of a Function."""
    return f.vector if LEGACY else f.x.petsc_vec


def gmsh_to_mesh(model, gdim):
    """dolfinx mesh and facet tags of the gmsh model in memory (gmshio's spelling varies)."""
    from dolfinx.io import gmshio
    out = gmshio.model_to_mesh(model, MPI.COMM_SELF, 0, gdim=gdim)
    if isinstance(out, tuple):
        return out[0], out[2]
    return out.mesh, out.facet_tags
