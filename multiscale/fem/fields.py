"""ParaView output: XDMF/HDF5 time series of the displacement and of cell fields; the L2 error
of a displacement against a closed form."""
import dolfinx.io
import numpy as np
import ufl
from dolfinx import fem

from multiscale.fem import compat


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
        # the geometry's own degree: CG1 on straight-sided cells, CG2 on 10-node tetrahedra
        self.U = compat.lagrange_space(msh, compat.geometry_degree(msh), shape=(model.dim,))
        self.W = compat.lagrange_space(msh, 0, family="DG")
        self._cg1 = compat.dofmap_array(self.U.dofmap)  # same local vertex order as the geometry dofmap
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
        self.u.x.array.reshape(-1, m.dim)[self._cg1.reshape(-1)] = disp[m.gdofs.reshape(-1)]
        w = m.gauss_weights().reshape(m.n_cells, m.n_qp)
        wdofs = compat.dofmap_array(self.W.dofmap).reshape(-1)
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


def l2_error(u, exact, degree=4):
    """(||u - exact||, ||exact||) in L2 over the mesh in its current geometry: exact(x (3, n)) ->
    (dim, n) values, interpolated into vector Lagrange of ``degree`` (its own error far below a
    quadratic element's) and integrated at a rule of twice that degree."""
    msh = u.function_space.mesh
    ue = fem.Function(compat.lagrange_space(msh, degree, shape=(msh.topology.dim,)))
    ue.interpolate(exact)
    dx = ufl.Measure("dx", domain=msh, metadata=compat.dx_metadata(2 * degree))
    err = fem.assemble_scalar(fem.form(ufl.inner(u - ue, u - ue) * dx))
    ref = fem.assemble_scalar(fem.form(ufl.inner(ue, ue) * dx))
    return float(np.sqrt(err)), float(np.sqrt(ref))
