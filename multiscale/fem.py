"""The dolfinx side of the FEM: meshes with named boundaries, spaces, forms, boundary
conditions and Gauss-point data. It knows no platen and no footing: problems
(multiscale/problems/) say which named boundary does what.

This is the only module that imports dolfinx, basix, ufl, petsc4py or gmsh; every call
whose spelling depends on the dolfinx version sits in a small function below
(tested on dolfinx 0.5.2 here and on 0.9.0 by make test-debian13).

Formulation (plane strain, updated Lagrangian, small strain within a step):
  displacement  quadrilaterals: vector serendipity degree 2 (8 nodes), 2x2 Gauss points;
                triangles: vector Lagrange degree 2 (6 nodes), 3 Gauss points
                (``quadrature_degree`` 2 either way); stress (3 Mandel components) and
                tangent (3x3) live in quadrature spaces, filled from numpy arrays
  residual      R(v) = int sigma . eps(v) dx + sum_b int p_b n . v ds_b
                (traction -p_b n on the current boundary b, p_b > 0 compression)
  Jacobian      J(du, v) = int eps(v) . D eps(du) dx
  Dirichlet     u_c = h * rate on a boundary or at a vertex, h the load step's increment
with eps(v) = [vx,x, vy,y, sqrt2 * (vx,y + vy,x)/2] the Mandel strain vector.
The mesh geometry is moved by each converged increment, so forms, normals and
Gauss points always refer to the current configuration.
"""
import dataclasses
import os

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
from dolfinx import mesh as dmesh  # noqa: E402
from petsc4py import PETSc  # noqa: E402

from multiscale.tensors import SQRT2  # noqa: E402

QUADRATURE_DEGREE = 2  # 2x2 Gauss on quadrilaterals

DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])
# 0.5 (Debian 12) spells spaces, elements and Expression.eval the old way; from
# 0.8 on (Debian 13 has 0.9) the basix.ufl / functionspace / eval(mesh, cells) way.
LEGACY = DOLFINX_VERSION < (0, 8)


# ---------------------------------------------------------------- version-specific calls

def _vector_s2_space(msh):
    if LEGACY:
        return fem.FunctionSpace(msh, ufl.VectorElement("S", msh.ufl_cell(), 2))
    import basix.ufl
    el = basix.ufl.element(basix.ElementFamily.serendipity, msh.basix_cell(), 2,
                           basix.LagrangeVariant.legendre, basix.DPCVariant.legendre, shape=(2,))
    return fem.functionspace(msh, el)


def _lagrange_space(msh, degree, shape=None, family="Lagrange"):
    if LEGACY:
        if shape is None:
            return fem.FunctionSpace(msh, (family, degree))
        return fem.VectorFunctionSpace(msh, (family, degree), dim=shape[0])
    return fem.functionspace(msh, (family, degree) if shape is None else (family, degree, shape))


def _quadrature_space(msh, shape):
    if LEGACY:
        cell = msh.ufl_cell()
        if len(shape) == 1:
            el = ufl.VectorElement("Quadrature", cell, degree=QUADRATURE_DEGREE, dim=shape[0], quad_scheme="default")
        else:
            el = ufl.TensorElement("Quadrature", cell, degree=QUADRATURE_DEGREE, shape=shape, quad_scheme="default")
        return fem.FunctionSpace(msh, el)
    import basix.ufl
    el = basix.ufl.quadrature_element(msh.topology.cell_name(), value_shape=shape, degree=QUADRATURE_DEGREE)
    return fem.functionspace(msh, el)


def _dx_metadata():
    if LEGACY:
        return {"quadrature_degree": QUADRATURE_DEGREE, "quadrature_scheme": "default"}
    return {"quadrature_degree": QUADRATURE_DEGREE}


def _eval(expr, msh, cells):
    """Expression values as (n_cells * n_points, value_size), cell-major, point-minor."""
    vals = expr.eval(cells) if LEGACY else expr.eval(msh, cells)
    return np.asarray(vals).reshape(len(cells) * expr.X().shape[0], -1)


def _dofmap_array(dofmap):
    """Cell -> dofs as a 2D array (0.5 gives an AdjacencyList)."""
    lst = dofmap.list
    if hasattr(lst, "array") and not isinstance(lst, np.ndarray):
        return np.asarray(lst.array).reshape(lst.num_nodes, -1)
    return np.asarray(lst)


def _geometry_dofmap(msh):
    dm = msh.geometry.dofmap
    if hasattr(dm, "array") and not isinstance(dm, np.ndarray):
        return np.asarray(dm.array).reshape(dm.num_nodes, -1)
    return np.asarray(dm)


def _petsc_vec(f):
    return f.vector if LEGACY else f.x.petsc_vec


def _gmsh_to_mesh(model):
    """dolfinx mesh and facet tags of the gmsh model in memory (gmshio's spelling varies)."""
    from dolfinx.io import gmshio
    out = gmshio.model_to_mesh(model, MPI.COMM_SELF, 0, gdim=2)
    if isinstance(out, tuple):
        return out[0], out[2]
    return out.mesh, out.facet_tags


# ---------------------------------------------------------------- meshes

CELL_TYPES = {"quadrilateral": "8-node serendipity, 2x2 Gauss points",
              "triangle": "6-node quadratic triangles, 3 Gauss points"}


@dataclasses.dataclass
class Mesh:
    """A dolfinx mesh with named boundaries: ``names`` maps a boundary's name to its facet tag."""
    mesh: object
    facet_tags: object
    names: dict
    source: str = "generated"

    def facets(self, name):
        return self.facet_tags.find(self.names[name])


def create_rectangle(width, height, nx, ny):
    """width x height rectangle, nx x ny quadrilaterals, origin at the bottom-left corner."""
    return dmesh.create_rectangle(MPI.COMM_SELF, [np.array([0.0, 0.0]), np.array([float(width), float(height)])],
                                  [int(nx), int(ny)], cell_type=dmesh.CellType.quadrilateral)


def _quadrature(msh):
    """Gauss points and weights of the mesh's cells (QUADRATURE_DEGREE), on the reference cell."""
    return basix.make_quadrature(getattr(basix.CellType, _cell_name(msh)), QUADRATURE_DEGREE)


def cell_count(msh):
    """(cells, Gauss points per cell) of a mesh, as Model will have them."""
    return msh.topology.index_map(msh.topology.dim).size_local, _quadrature(msh)[0].shape[0]


def tag_boundary(msh, markers, rest=None):
    """Name the exterior facets: markers is name -> f(midpoints (m, 3)) -> bool mask, in the
    order of their tags 1, 2, ...; facets that no marker takes get the name ``rest`` (the next
    tag), or are refused when rest is None."""
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)
    facets = dmesh.exterior_facet_indices(msh.topology)
    mid = dmesh.compute_midpoints(msh, fdim, facets)
    names = {name: k + 1 for k, name in enumerate(markers)}
    tags = np.zeros(len(facets), dtype=np.int32)
    if rest is not None:
        names[rest] = len(names) + 1
        tags[:] = names[rest]
    for name, mark in markers.items():
        tags[np.asarray(mark(mid), dtype=bool)] = names[name]
    if np.any(tags == 0):
        raise ValueError(f"{np.count_nonzero(tags == 0)} boundary facets belong to no named boundary")
    order = np.argsort(facets)
    return Mesh(msh, dmesh.meshtags(msh, fdim, facets[order].astype(np.int32), tags[order]), names)


def boundary_points(mesh, name):
    """Coordinates (m, 2) of the mesh vertices on a named boundary."""
    msh = mesh.mesh
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, 0)
    msh.topology.create_connectivity(0, msh.topology.dim)  # compute_midpoints of vertices needs it (0.9)
    conn = msh.topology.connectivity(fdim, 0)
    facets = mesh.facets(name)
    verts = np.unique(np.concatenate([conn.links(f) for f in facets])) if len(facets) else np.zeros(0, np.int32)
    return dmesh.compute_midpoints(msh, 0, verts.astype(np.int32))[:, :2]


def make_msh(geo, out):
    """Mesh a gmsh .geo source (2D) and write the .msh file (format 4.1)."""
    import gmsh
    gmsh.initialize(["", "-v", "2"])
    try:
        gmsh.open(str(geo))
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        tmp = str(out) + ".part.msh"
        gmsh.write(tmp)
        os.replace(tmp, str(out))
    finally:
        gmsh.finalize()
    return out


def read_mesh(path):
    """A gmsh .msh file -> Mesh; its physical curve groups name the boundaries. Quadrilateral or
    triangular cells of degree 1; ValueError says what is wrong with the file."""
    try:
        import gmsh
    except ImportError as exc:
        raise ValueError(f"reading {path} needs the gmsh python module (Debian's python3-gmsh, "
                         f"installed by make setup), which is not importable: {exc}") from exc
    try:  # gmsh would parse anything else as a .geo script (and keep its parser's state)
        with open(path, "rb") as fh:
            head = fh.read(64)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read it ({exc.strerror})") from None
    if not head.lstrip().startswith(b"$MeshFormat"):
        raise ValueError(f"{path}: not a gmsh .msh file (no $MeshFormat header; make it from a .geo with "
                         f"python -m multiscale mesh)")
    gmsh.initialize(["", "-v", "0"])
    try:
        try:
            gmsh.open(str(path))
        except Exception as exc:  # gmsh raises a bare Exception with its own message
            raise ValueError(f"{path}: gmsh cannot read it ({exc})") from None
        names = {}
        for dim, tag in gmsh.model.getPhysicalGroups():
            if dim == 1:
                names[gmsh.model.getPhysicalName(dim, tag) or str(tag)] = tag
        if not any(dim == 2 for dim, _ in gmsh.model.getPhysicalGroups()):
            raise ValueError(f"{path}: no physical surface (a 2D physical group holding the cells)")
        types = {gmsh.model.mesh.getElementProperties(t)[0].split()[0].lower()
                 for t in gmsh.model.mesh.getElementTypes(2)}
        props = [gmsh.model.mesh.getElementProperties(t) for t in gmsh.model.mesh.getElementTypes(2)]
        if len(types) != 1 or not types <= set(CELL_TYPES) or any(p[2] != 1 for p in props):
            got = ", ".join(sorted(p[0] for p in props)) or "none"
            raise ValueError(f"{path}: the cells must be all quadrilaterals or all triangles of order 1 "
                             f"(got {got})")
        msh, ft = _gmsh_to_mesh(gmsh.model)
    finally:
        gmsh.finalize()
    return Mesh(msh, ft, names, source=str(path))


def _cell_name(msh):
    return msh.topology.cell_type.name


def mandel_strain(v):
    e = ufl.sym(ufl.grad(v))
    return ufl.as_vector([e[0, 0], e[1, 1], SQRT2 * e[0, 1]])


def lu_solver_type():
    """MUMPS when PETSc has it, else PETSc's own LU."""
    return "mumps" if PETSc.Sys.hasExternalPackage("mumps") else "petsc"


# ---------------------------------------------------------------- the model

@dataclasses.dataclass(frozen=True)
class Dirichlet:
    """u[component] prescribed on a named boundary, or at the mesh vertex at a point (x, y):
    its increment in a load step is h * rate (h the step's load-parameter increment)."""
    boundary: object  # a boundary name, or an (x, y) point
    component: int
    rate: float = 0.0


@dataclasses.dataclass(frozen=True)
class Traction:
    """A normal pressure (compression positive) on a named boundary of the current configuration:
    pressure + rate * load parameter."""
    boundary: str
    pressure: float
    rate: float = 0.0


class Model:
    """Spaces, forms, boundary conditions and Gauss-point data of one plane-strain body.

    ``du`` is the displacement increment of the current load step (the Newton unknown);
    material data enter through ``set_gauss(stress, tangent)``. Boundary conditions refer to
    the mesh's named boundaries; every name must be used, and every name used must exist."""

    def __init__(self, mesh, dirichlet, tractions=(), free=()):
        msh = mesh.mesh
        used = {d.boundary for d in dirichlet if isinstance(d.boundary, str)} | {t.boundary for t in tractions}
        missing = sorted(used - set(mesh.names))
        if missing:
            raise ValueError(f"{mesh.source}: no boundary named {', '.join(missing)} "
                             f"(it has {', '.join(mesh.names) or 'none'})")
        unused = sorted(set(mesh.names) - used - set(free))
        if unused:
            raise ValueError(f"{mesh.source}: boundary {', '.join(unused)} has no boundary condition "
                             f"(this problem uses {', '.join(sorted(used | set(free)))})")
        cell = _cell_name(msh)
        if cell not in CELL_TYPES:
            raise ValueError(f"{mesh.source}: unsupported cell type {cell} (supported: {', '.join(CELL_TYPES)})")
        self.mesh = msh
        self.tagged = mesh
        self.dirichlet, self.tractions = list(dirichlet), list(tractions)
        tdim = msh.topology.dim
        self.n_cells = msh.topology.index_map(tdim).size_local
        self.cells = np.arange(self.n_cells, dtype=np.int32)
        basix_cell = getattr(basix.CellType, cell)
        self.qpoints, self.qweights = _quadrature(msh)
        self.n_qp = self.qpoints.shape[0]
        self.n_points = self.n_cells * self.n_qp

        self.V = _vector_s2_space(msh) if cell == "quadrilateral" else _lagrange_space(msh, 2, shape=(2,))
        self.Q3 = _quadrature_space(msh, (3,))
        self.Q9 = _quadrature_space(msh, (3, 3))
        # Quadrature dofs are (cell, point) blocks; keep the map rather than assume identity.
        self.qdofs = _dofmap_array(self.Q3.dofmap).reshape(-1)
        if not np.array_equal(np.sort(self.qdofs), np.arange(self.n_points)):
            raise RuntimeError("unexpected quadrature dofmap")
        self.du = fem.Function(self.V, name="du")
        self.stress_q = fem.Function(self.Q3, name="stress")
        self.tangent_q = fem.Function(self.Q9, name="tangent")
        self.x0 = msh.geometry.x[:, :2].copy()

        dx = ufl.Measure("dx", domain=msh, metadata=_dx_metadata())
        self._ds = ufl.Measure("ds", domain=msh, subdomain_data=mesh.facet_tags)
        v, w = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        n = ufl.FacetNormal(msh)
        internal = ufl.inner(self.stress_q, mandel_strain(v)) * dx
        self.internal_form = fem.form(internal)
        self.pressures = [fem.Constant(msh, PETSc.ScalarType(t.pressure)) for t in self.tractions]
        residual = internal
        for t, p in zip(self.tractions, self.pressures):
            residual = residual + p * ufl.inner(n, v) * self._ds(mesh.names[t.boundary])
        self.residual_form = fem.form(residual)
        self.jacobian_form = fem.form(ufl.inner(ufl.dot(self.tangent_q, mandel_strain(w)), mandel_strain(v)) * dx)
        self._lengths = {}

        self._strain_expr = fem.Expression(mandel_strain(self.du), self.qpoints)
        self._coord_expr = fem.Expression(ufl.SpatialCoordinate(msh), self.qpoints)
        self._detj_expr = fem.Expression(abs(ufl.JacobianDeterminant(msh)), self.qpoints)
        ref_vertices = basix.geometry(basix_cell)  # geometry dofmap order (degree-1 geometry)
        self._vertex_expr = fem.Expression(self.du, ref_vertices)
        self._gdofs = _geometry_dofmap(msh)
        if self._gdofs.shape[1] != ref_vertices.shape[0]:
            raise ValueError(f"{mesh.source}: the FEM needs a degree-1 geometry (straight-sided cells)")

        self._make_bcs()
        self._A = dolfinx.fem.petsc.create_matrix(self.jacobian_form)
        self._b = dolfinx.fem.petsc.create_vector(self.residual_form)
        self._f = dolfinx.fem.petsc.create_vector(self.internal_form)
        self._x = self._b.duplicate()
        self.ksp = PETSc.KSP().create(msh.comm)
        self.ksp.setType("preonly")
        self.ksp.getPC().setType("lu")
        self.ksp.getPC().setFactorSolverType(lu_solver_type())

    # ---- setup

    def _entities(self, where):
        """(dim, entities) of a boundary name or of the vertex at a point."""
        fdim = self.mesh.topology.dim - 1
        if isinstance(where, str):
            return fdim, self.tagged.facets(where)
        x = self.mesh.geometry.x
        tol = 1e-8 * float(np.ptp(x[:, :2], axis=0).max())
        verts = dmesh.locate_entities_boundary(
            self.mesh, 0, lambda p: (np.abs(p[0] - where[0]) < tol) & (np.abs(p[1] - where[1]) < tol))
        if len(verts) != 1:
            raise ValueError(f"{self.tagged.source}: no mesh vertex on the boundary at "
                             f"({where[0]:g}, {where[1]:g}) for a point constraint")
        return 0, verts

    def _dofs(self, where, component):
        Vc, _ = self.V.sub(component).collapse()
        dim, entities = self._entities(where)
        return fem.locate_dofs_topological((self.V.sub(component), Vc), dim, entities), Vc

    def _make_bcs(self):
        """Function-valued even for zero: dolfinx refuses constants on S2, whose edge dofs are
        moments, not point values."""
        self.bcs, fixed, self.prescribed = [], [], []
        for d in self.dirichlet:
            dofs, Vc = self._dofs(d.boundary, d.component)
            g = fem.Function(Vc)
            self.bcs.append(fem.dirichletbc(g, dofs, self.V.sub(d.component)))
            fixed.append(np.asarray(dofs[0]))
            if d.rate != 0.0:
                self.prescribed.append((g, d.rate))
        self.fixed_dofs = np.unique(np.concatenate(fixed)) if fixed else np.zeros(0, dtype=np.int32)
        # Reaction weights: dof values of the constant unit fields e_x, e_y (edge dofs are moments).
        self._unit = []
        for c in range(2):
            e = fem.Function(self.V)
            e.interpolate(lambda x, c=c: np.vstack([np.full(x.shape[1], float(c == 0)),
                                                    np.full(x.shape[1], float(c == 1))]))
            self._unit.append(e.x.array.copy())
        self._reaction_dofs = {}

    # ---- the load

    def set_load(self, increment, load):
        """This step's load-parameter increment h and the value it reaches: prescribed
        displacements get h * rate, pressures pressure + rate * load."""
        for g, rate in self.prescribed:
            g.interpolate(lambda x, v=float(increment * rate): np.full(x.shape[1], v))
        for t, p in zip(self.tractions, self.pressures):
            if t.rate != 0.0:
                p.value = t.pressure + t.rate * load

    # ---- Gauss-point data

    def _to_q(self, values, func, size):
        func.x.array.reshape(-1, size)[self.qdofs] = values.reshape(self.n_points, size)

    def set_gauss(self, stress, tangent):
        """Write (n,3) stresses and (n,3,3) tangents, in Gauss-point order, into the forms."""
        self._to_q(np.asarray(stress, dtype=float), self.stress_q, 3)
        self._to_q(np.asarray(tangent, dtype=float), self.tangent_q, 9)

    def gauss_values(self, func, size):
        """Quadrature function -> (n, size) in Gauss-point order."""
        return func.x.array.reshape(-1, size)[self.qdofs].copy()

    def strain_increment(self):
        """Mandel sym grad(du) at the Gauss points, (n, 3)."""
        return _eval(self._strain_expr, self.mesh, self.cells)

    def gauss_coordinates(self):
        """Current Gauss-point coordinates, (n, 2)."""
        return _eval(self._coord_expr, self.mesh, self.cells)[:, :2]

    def gauss_weights(self):
        """Current integration weights |det J| w, (n,); they sum to the area."""
        detj = _eval(self._detj_expr, self.mesh, self.cells).reshape(self.n_cells, self.n_qp)
        return (detj * self.qweights[None, :]).reshape(-1)

    def gauss_cells(self):
        """The cell of each Gauss point, (n,)."""
        return np.repeat(self.cells, self.n_qp)

    # ---- assembly and the Newton correction

    def assemble_residual(self, form=None):
        """R (or the given linear form) as a PETSc vector, no BCs applied."""
        form = self.residual_form if form is None else form
        b = self._b if form is self.residual_form else self._f
        with b.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b

    def assemble_jacobian(self, bcs=True):
        self._A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(self._A, self.jacobian_form, bcs=self.bcs if bcs else [])
        self._A.assemble()
        return self._A

    def newton_correction(self):
        """One linearisation at the current du and Gauss data.

        Returns (delta, r_free, f_int): the correction to subtract from du (it
        carries the prescribed increment on the Dirichlet dofs), ||R|| over the
        free dofs and ||F_int|| over all dofs."""
        f_int = np.linalg.norm(self.assemble_residual(self.internal_form).array)
        b = self.assemble_residual()
        r = b.array.copy()
        r[self.fixed_dofs] = 0.0
        r_free = np.linalg.norm(r)
        self.free_residual = r  # kept: the solver compares successive re-evaluations
        A = self.assemble_jacobian()
        x0 = _petsc_vec(self.du)
        dolfinx.fem.petsc.apply_lifting(b, [self.jacobian_form], [self.bcs], [x0], -1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dolfinx.fem.petsc.set_bc(b, self.bcs, x0, -1.0)
        self.ksp.setOperators(A)
        self.ksp.solve(b, self._x)
        return self._x.array.copy(), r_free, f_int

    # ---- geometry

    def vertex_increment(self):
        """du at the geometry nodes, (n_nodes, 2) (evaluated, not read from S2 dofs)."""
        vals = _eval(self._vertex_expr, self.mesh, self.cells)
        out = np.zeros((self.mesh.geometry.x.shape[0], 2))
        out[self._gdofs.reshape(-1)] = vals[:, :2]
        return out

    def move_mesh(self):
        """Add the converged increment du to the geometry (updated Lagrangian)."""
        self.mesh.geometry.x[:, :2] += self.vertex_increment()

    def coordinates(self):
        return self.mesh.geometry.x[:, :2].copy()

    def set_coordinates(self, xy):
        self.mesh.geometry.x[:, :2] = xy

    # ---- boundary resultants

    def boundary_length(self, name):
        """Current length of a named boundary."""
        if name not in self._lengths:
            one = fem.Constant(self.mesh, PETSc.ScalarType(1.0))
            self._lengths[name] = fem.form(one * self._ds(self.tagged.names[name]))
        return float(fem.assemble_scalar(self._lengths[name]))

    def reaction(self, name, component):
        """Force (per unit thickness) of the body on the boundary ``name`` in direction
        ``component`` at the current Gauss stresses: the residual R = F_int - F_ext at that
        boundary's dofs, weighted by the dof values of a unit translation (virtual work).
        Meaningful where the displacement is prescribed."""
        key = (name, component)
        if key not in self._reaction_dofs:
            dofs = np.asarray(self._dofs(name, component)[0][0])
            self._reaction_dofs[key] = (dofs, self._unit[component][dofs].copy())
        dofs, weights = self._reaction_dofs[key]
        b = self.assemble_residual()
        return float(np.dot(b.array[dofs], weights))

    def mean_stress(self, stress):
        """Volume average of the Gauss-point stresses (current configuration), (3,)."""
        w, s = self.gauss_weights(), np.asarray(stress)
        return np.array([np.dot(w, s[:, i]) for i in range(s.shape[1])]) / w.sum()


# ---------------------------------------------------------------- ParaView output

def xdmf_data(path):
    """The HDF5 file dolfinx's XDMFFile keeps an .xdmf file's arrays in."""
    return str(path)[:-len(".xdmf")] + ".h5"


class FieldWriter:
    """XDMF/HDF5 time series on the reference mesh: the displacement (CG1, from the
    geometry-node motion; warp by vector 'displacement' in ParaView) and cell fields
    (DG0, the L2 projection of Gauss-point data: quadrature-weighted cell means).

    The file is opened for each step's write and closed after it: an HDF5 file left open is
    unreadable after a kill, all of it, while a closed one is whole and can be copied into a
    checkpoint. append: go on with a file an earlier writer closed (a resume)."""

    def __init__(self, model, path, append=False):
        self.model, self.path = model, str(path)
        msh = model.mesh
        self.U = _lagrange_space(msh, 1, shape=(2,))
        self.W = _lagrange_space(msh, 0, family="DG")
        self._cg1 = _dofmap_array(self.U.dofmap)  # same local vertex order as the geometry dofmap
        self.u = fem.Function(self.U, name="displacement")
        self.fields = {}
        if append:
            return
        current = model.coordinates()
        model.set_coordinates(model.x0)  # the grid is written once, in the reference configuration
        try:
            with dolfinx.io.XDMFFile(msh.comm, self.path, "w") as f:
                f.write_mesh(msh)
        finally:
            model.set_coordinates(current)

    def write(self, t, gauss_fields):
        """gauss_fields: name -> (n,) Gauss-point values."""
        m = self.model
        disp = m.coordinates() - m.x0
        self.u.x.array.reshape(-1, 2)[self._cg1.reshape(-1)] = disp[m._gdofs.reshape(-1)]
        w = m.gauss_weights().reshape(m.n_cells, m.n_qp)
        wdofs = _dofmap_array(self.W.dofmap).reshape(-1)
        with dolfinx.io.XDMFFile(m.mesh.comm, self.path, "a") as file:
            file.write_function(self.u, t)
            for name, vals in gauss_fields.items():
                f = self.fields.get(name)
                if f is None:
                    f = self.fields[name] = fem.Function(self.W, name=name)
                vals = np.asarray(vals, dtype=float).reshape(m.n_cells, m.n_qp)
                f.x.array[wdofs] = (vals * w).sum(axis=1) / w.sum(axis=1)
                file.write_function(f, t)

    def files(self):
        """The XDMF file and its HDF5 data, closed between writes."""
        return self.path, xdmf_data(self.path)
