"""The dolfinx side of the FEM: meshes with named boundaries, Gauss-point data, boundary
conditions, the Newton system and field output. It knows no platen and no footing: problems
(multiscale/problems/) say which named boundary does what.

This package is the only place that imports dolfinx, basix, ufl, petsc4py or gmsh, and every
call whose spelling depends on the dolfinx version sits in compat, imported first (it starts
PETSc). The dimension comes from the mesh (Model.dim); Mandel sizes from multiscale.tensors.

  compat   PETSc start-up, dolfinx-version-dependent calls
  mesh     Mesh, generated and gmsh meshes (2D and 3D), tags, the cell types and their elements, volume
  gauss    GaussData: quadrature rule, quadrature spaces and dofmap, values at the points
  bcs      Dirichlet, RigidMotion, Traction, Shear, dofs of a boundary or a point, reaction
           and moment weights
  system   Model: forms, assembly, the linear solve, mesh motion, resultants
  fields   FieldWriter (XDMF/HDF5), xdmf_data, l2_error (against a closed form)
"""
from multiscale.fem import compat  # noqa: F401 (first: it starts PETSc before dolfinx loads)
from multiscale.fem.compat import DOLFINX_VERSION, LEGACY, geometry_dofmap, lagrange_space  # noqa: F401
from multiscale.fem.mesh import (CELL_TYPES, ELEMENTS, Mesh, boundary_points, cell_name,  # noqa: F401
                                 create_box, create_rectangle, make_msh, read_mesh, tag_boundary, volume)
from multiscale.fem.gauss import QUADRATURE_DEGREE, GaussData, cell_count, mandel_strain  # noqa: F401
from multiscale.fem.bcs import BoundaryConditions, Dirichlet, RigidMotion, Shear, Traction, normal_axis  # noqa: F401
from multiscale.fem.system import Model, displacement_space, lu_solver_type  # noqa: F401
from multiscale.fem.fields import FieldWriter, l2_error, xdmf_data  # noqa: F401
