"""The dolfinx side of the FEM: mesh, spaces, forms, boundary conditions and Gauss-point data.

This is the only module that imports dolfinx, basix, ufl or petsc4py; every call
whose spelling depends on the dolfinx version sits in a small function below
(tested on dolfinx 0.5.2 here and on 0.9.0 by make test-debian13).

Formulation (plane strain, updated Lagrangian, small strain within a step):
  displacement  vector serendipity degree 2 (8-node quadrilateral)
  quadrature    2x2 Gauss (``quadrature_degree`` 2); stress (3 Mandel comps) and
                tangent (3x3) live in quadrature spaces, filled from numpy arrays
  residual      R(v) = int sigma . eps(v) dx + int p n . v ds_lateral
                (traction -p n on the current lateral boundary, p > 0 compression)
  Jacobian      J(du, v) = int eps(v) . D eps(du) dx
with eps(v) = [vx,x, vy,y, sqrt2 * (vx,y + vy,x)/2] the Mandel strain vector.
The mesh geometry is moved by each converged increment, so forms, normals and
Gauss points always refer to the current configuration.
"""
import math

import numpy as np
import petsc4py

# PETSc's own signal handlers would turn a SIGPIPE from a dead RVE worker's socket,
# or a Ctrl-C, into an MPI_Abort: Python's handling (exceptions, clean shutdown) must win
petsc4py.init(["multiscale", "-no_signal_handler"])

import basix  # noqa: E402
import dolfinx  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402
import ufl  # noqa: E402
from dolfinx import fem  # noqa: E402
from dolfinx import mesh as dmesh  # noqa: E402
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

SQRT2 = math.sqrt(2.0)
QUADRATURE_DEGREE = 2  # 2x2 Gauss on quadrilaterals
BOTTOM, TOP, LATERAL = 1, 2, 3  # facet tags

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


def _read_gmsh(path):
    try:
        from dolfinx.io import gmshio
        import gmsh  # noqa: F401  (gmshio needs the gmsh python module)
    except ImportError as exc:
        raise RuntimeError(f"reading {path} needs the gmsh python module (pip/apt 'gmsh'), "
                           f"which is not importable: {exc}") from exc
    out = gmshio.read_from_msh(str(path), MPI.COMM_WORLD, 0, gdim=2)
    return out[0] if isinstance(out, tuple) else out.mesh


# ---------------------------------------------------------------- meshes

def create_rectangle(width, height, nx, ny):
    """width x height rectangle, nx x ny quadrilaterals, origin at the bottom-left corner."""
    return dmesh.create_rectangle(MPI.COMM_WORLD, [np.array([0.0, 0.0]), np.array([float(width), float(height)])],
                                  [int(nx), int(ny)], cell_type=dmesh.CellType.quadrilateral)


def read_mesh(path):
    """A quadrilateral mesh from a gmsh .msh file; bottom/top platens are the facets at min/max y."""
    msh = _read_gmsh(path)
    if msh.topology.cell_type != dmesh.CellType.quadrilateral:
        raise ValueError(f"{path}: the FEM needs quadrilateral cells, got {msh.topology.cell_type.name}")
    return msh


def mandel_strain(v):
    e = ufl.sym(ufl.grad(v))
    return ufl.as_vector([e[0, 0], e[1, 1], SQRT2 * e[0, 1]])


def lu_solver_type():
    """MUMPS when PETSc has it, else PETSc's own LU."""
    return "mumps" if PETSc.Sys.hasExternalPackage("mumps") else "petsc"


# ---------------------------------------------------------------- the model

class Model:
    """Spaces, forms, boundary conditions and Gauss-point data of one biaxial specimen.

    ``du`` is the displacement increment of the current load step (the Newton
    unknown); material data enter through ``set_gauss(stress, tangent)``."""

    def __init__(self, msh, platens="smooth", pressure=0.0):
        if msh.comm.size != 1:
            raise RuntimeError("the FEM runs serially (parallelism is in the RVE pool); run without mpirun")
        if platens not in ("smooth", "rough"):
            raise ValueError(f"platens must be 'smooth' or 'rough', got {platens!r}")
        self.mesh = msh
        self.platens = platens
        tdim = msh.topology.dim
        self.n_cells = msh.topology.index_map(tdim).size_local
        self.cells = np.arange(self.n_cells, dtype=np.int32)
        self.qpoints, self.qweights = basix.make_quadrature(basix.CellType.quadrilateral, QUADRATURE_DEGREE)
        self.n_qp = self.qpoints.shape[0]
        self.n_points = self.n_cells * self.n_qp

        self.V = _vector_s2_space(msh)
        self.Q3 = _quadrature_space(msh, (3,))
        self.Q9 = _quadrature_space(msh, (3, 3))
        # Quadrature dofs are (cell, point) blocks; keep the map rather than assume identity.
        self.qdofs = _dofmap_array(self.Q3.dofmap).reshape(-1)
        if not np.array_equal(np.sort(self.qdofs), np.arange(self.n_points)):
            raise RuntimeError("unexpected quadrature dofmap")
        self.du = fem.Function(self.V, name="du")
        self.stress_q = fem.Function(self.Q3, name="stress")
        self.tangent_q = fem.Function(self.Q9, name="tangent")
        self.pressure = fem.Constant(msh, PETSc.ScalarType(pressure))

        x = msh.geometry.x
        self.x0 = x[:, :2].copy()
        self.ymin, self.ymax = float(x[:, 1].min()), float(x[:, 1].max())
        self.xmin, self.xmax = float(x[:, 0].min()), float(x[:, 0].max())
        self.H0 = self.ymax - self.ymin
        self.facet_tags = self._tag_facets()

        dx = ufl.Measure("dx", domain=msh, metadata=_dx_metadata())
        ds = ufl.Measure("ds", domain=msh, subdomain_data=self.facet_tags)
        v, w = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        n = ufl.FacetNormal(msh)
        internal = ufl.inner(self.stress_q, mandel_strain(v)) * dx
        self.internal_form = fem.form(internal)
        self.residual_form = fem.form(internal + self.pressure * ufl.inner(n, v) * ds(LATERAL))
        self.jacobian_form = fem.form(ufl.inner(ufl.dot(self.tangent_q, mandel_strain(w)), mandel_strain(v)) * dx)
        one = fem.Constant(msh, PETSc.ScalarType(1.0))
        self.top_length_form = fem.form(one * ds(TOP))

        self._strain_expr = fem.Expression(mandel_strain(self.du), self.qpoints)
        self._coord_expr = fem.Expression(ufl.SpatialCoordinate(msh), self.qpoints)
        self._detj_expr = fem.Expression(abs(ufl.JacobianDeterminant(msh)), self.qpoints)
        ref_vertices = basix.geometry(basix.CellType.quadrilateral)  # geometry dofmap order (degree-1 geometry)
        self._vertex_expr = fem.Expression(self.du, ref_vertices)
        self._gdofs = _geometry_dofmap(msh)
        if self._gdofs.shape[1] != ref_vertices.shape[0]:
            raise ValueError("the FEM needs a degree-1 (4-node) quadrilateral geometry")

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

    def _tag_facets(self):
        """Bottom/top platens: exterior facets at min/max y of the initial mesh; the rest is lateral."""
        msh = self.mesh
        fdim = msh.topology.dim - 1
        msh.topology.create_connectivity(fdim, msh.topology.dim)
        facets = dmesh.exterior_facet_indices(msh.topology)
        mid = dmesh.compute_midpoints(msh, fdim, facets)
        tol = 1e-8 * self.H0
        tags = np.full(len(facets), LATERAL, dtype=np.int32)
        tags[np.abs(mid[:, 1] - self.ymin) < tol] = BOTTOM
        tags[np.abs(mid[:, 1] - self.ymax) < tol] = TOP
        order = np.argsort(facets)
        self.facets = {t: facets[tags == t] for t in (BOTTOM, TOP, LATERAL)}
        return dmesh.meshtags(msh, fdim, facets[order].astype(np.int32), tags[order])

    def _bc(self, component, dim, entities, value=None):
        """u_component = value on the dofs of the given entities. Function-valued even for
        zero: dolfinx refuses constants on S2, whose edge dofs are moments, not point values."""
        Vc, _ = self.V.sub(component).collapse()
        dofs = fem.locate_dofs_topological((self.V.sub(component), Vc), dim, entities)
        g = fem.Function(Vc) if value is None else value
        return fem.dirichletbc(g, dofs, self.V.sub(component)), np.asarray(dofs[0]), Vc

    def _make_bcs(self):
        fdim = self.mesh.topology.dim - 1
        bc_bottom, bottom_y, V1 = self._bc(1, fdim, self.facets[BOTTOM])
        self.platen_uy = fem.Function(V1)  # prescribed top u_y increment
        bc_top, top_y, _ = self._bc(1, fdim, self.facets[TOP], self.platen_uy)
        bcs, fixed = [bc_bottom, bc_top], [bottom_y, top_y]
        if self.platens == "rough":
            for f in (self.facets[BOTTOM], self.facets[TOP]):
                bc, dofs, _ = self._bc(0, fdim, f)
                bcs.append(bc)
                fixed.append(dofs)
        else:
            xc = 0.5 * (self.xmin + self.xmax)
            tol = 1e-8 * (self.xmax - self.xmin)
            verts = dmesh.locate_entities_boundary(
                self.mesh, 0, lambda x: (np.abs(x[0] - xc) < tol) & (np.abs(x[1] - self.ymin) < tol))
            if len(verts) != 1:
                raise ValueError("smooth platens need a mesh node at the bottom centre to fix u_x "
                                 "(use an even nx); none found")
            bc, dofs, _ = self._bc(0, 0, verts)
            bcs.append(bc)
            fixed.append(dofs)
        self.bcs = bcs
        self.fixed_dofs = np.unique(np.concatenate(fixed))
        self.top_y_dofs = top_y
        # Reaction weights: dof values of the constant field e_y (edge dofs are moments).
        ey = fem.Function(self.V)
        ey.interpolate(lambda x: np.vstack([np.zeros(x.shape[1]), np.ones(x.shape[1])]))
        self.top_y_weights = ey.x.array[self.top_y_dofs].copy()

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

    # ---- assembly and the Newton correction

    def set_platen_displacement(self, uy):
        """Prescribed top-platen y-displacement increment of this step."""
        self.platen_uy.interpolate(lambda x: np.full(x.shape[1], float(uy)))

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

    # ---- platen and lateral resultants

    def top_length(self):
        return float(fem.assemble_scalar(self.top_length_form))

    def platen_force(self):
        """Vertical force (per unit thickness) of the body on the top platen at the current
        Gauss stresses: the residual R = F_int - F_ext at the top y-dofs, weighted by the dof
        values of a unit vertical translation (virtual work of the platen)."""
        b = self.assemble_residual()
        return float(np.dot(b.array[self.top_y_dofs], self.top_y_weights))

    def platen_stress(self):
        """Platen force / current platen length (Pa, compression negative)."""
        return self.platen_force() / self.top_length()

    def lateral_stress(self, stress):
        """Volume average of sigma_xx over the Gauss points (current configuration).
        By equilibrium it equals the mean lateral boundary traction; a check on the load."""
        w = self.gauss_weights()
        return float(np.dot(w, np.asarray(stress)[:, 0]) / w.sum())


# ---------------------------------------------------------------- ParaView output

class FieldWriter:
    """XDMF/HDF5 time series on the reference mesh: the displacement (CG1, from the
    geometry-node motion; warp by vector 'displacement' in ParaView) and cell fields
    (DG0, the L2 projection of Gauss-point data: quadrature-weighted cell means)."""

    def __init__(self, model, path):
        self.model = model
        msh = model.mesh
        self.U = _lagrange_space(msh, 1, shape=(2,))
        self.W = _lagrange_space(msh, 0, family="DG")
        self._cg1 = _dofmap_array(self.U.dofmap)  # same local vertex order as the geometry dofmap
        self.u = fem.Function(self.U, name="displacement")
        self.fields = {}
        self.file = dolfinx.io.XDMFFile(msh.comm, str(path), "w")
        current = model.coordinates()
        model.set_coordinates(model.x0)  # the grid is written once, in the reference configuration
        try:
            self.file.write_mesh(msh)
        finally:
            model.set_coordinates(current)

    def write(self, t, gauss_fields):
        """gauss_fields: name -> (n,) Gauss-point values."""
        m = self.model
        disp = m.coordinates() - m.x0
        self.u.x.array.reshape(-1, 2)[self._cg1.reshape(-1)] = disp[m._gdofs.reshape(-1)]
        self.file.write_function(self.u, t)
        w = m.gauss_weights().reshape(m.n_cells, m.n_qp)
        wdofs = _dofmap_array(self.W.dofmap).reshape(-1)
        for name, vals in gauss_fields.items():
            f = self.fields.get(name)
            if f is None:
                f = self.fields[name] = fem.Function(self.W, name=name)
            vals = np.asarray(vals, dtype=float).reshape(m.n_cells, m.n_qp)
            f.x.array[wdofs] = (vals * w).sum(axis=1) / w.sum(axis=1)
            self.file.write_function(f, t)

    def close(self):
        self.file.close()
