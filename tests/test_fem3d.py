"""3D FEM against a closed form: Lame's thick-walled sphere under inner pressure, an octant of a
real spherical shell (meshes/sphere_shell.geo, gmsh's OpenCASCADE kernel) in 10-node tetrahedra
with their second-order nodes on the spheres, at three sizes: the L2 displacement error falls
as h^3, the quadratic element's rate; straight-sided cells stop at the faceted boundary's h^2.
And 3D gmsh files: what read_mesh takes and what it refuses."""
import numpy as np
import pytest

from closed_forms import A, B, fitted_rate, rates, shell_error, shell_mesh
from multiscale import fem


SIZES = (0.35, 0.25, 0.18)  # gmsh element sizes: 569, 1452 and 3540 cells


def test_lame_sphere_converges_at_the_quadratic_rate(tmp_path):
    rows = [shell_error(str(tmp_path), h) for h in SIZES]
    # measured (docs/triaxial/lame_sphere.json): 5.0e-3, 1.9e-3, 7.4e-4, orders 3.2 and 3.1 (the
    # coarser h = 0.5 lies before the asymptote: 2.0 from it). A wrong traction, modulus or tag is
    # off by far more than 0.1 %; an element or a geometry one degree short converges an order
    # slower (the test below)
    assert rows[-1]["error"] < 1e-3, rows
    assert min(rates(rows)) > 2.7 and fitted_rate(rows) > 2.7, (rows, rates(rows))


def test_straight_sided_shell_stops_at_the_boundary_rate(tmp_path):
    """The same shell with a straight-sided geometry (4-node cells, P2 displacement): the radius
    error of the facets, O(h^2), bounds the rate (measured 1.75 and 1.91, errors 3.4e-2 to 1.1e-2);
    the curved geometry is what h^3 needs."""
    rows = [shell_error(str(tmp_path), h, order=1) for h in SIZES]
    assert all(1.5 < r < 2.3 for r in rates(rows)), (rows, rates(rows))
    assert rows[-1]["error"] > 5e-3, rows


def test_a_shell_mesh_moves_all_its_nodes(tmp_path):
    """A degree-2 geometry moves its mid-edge nodes too: a uniform expansion u = e x keeps them on
    the scaled spheres."""
    mesh = shell_mesh(str(tmp_path), 0.5)
    assert set(mesh.names) == {"inner", "outer", "x0", "y0", "z0"} and fem.cell_name(mesh.mesh) == "tetrahedron"
    model = fem.Model(mesh, [fem.Dirichlet("x0", 0), fem.Dirichlet("y0", 1), fem.Dirichlet("z0", 2)],
                      free=("inner", "outer"))
    e = 1e-2
    model.du.interpolate(lambda x: e * x)
    x0 = model.coordinates()
    model.move_mesh()
    np.testing.assert_allclose(model.coordinates(), (1 + e) * x0, rtol=1e-12, atol=1e-14)
    assert fem.volume(model.mesh) == pytest.approx((1 + e) ** 3 * np.pi / 6 * (B ** 3 - A ** 3), rel=2e-4)


WEDGES_GEO = """// extruded in layers of a triangle mesh: 6-node prisms, no cell type the FEM takes
Point(1) = {0, 0, 0, 0.5}; Point(2) = {1, 0, 0, 0.5}; Point(3) = {0, 1, 0, 0.5};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 1};
Curve Loop(1) = {1, 2, 3}; Plane Surface(1) = {1};
out[] = Extrude {0, 0, 1} { Surface{1}; Layers{2}; Recombine; };
Physical Surface("bottom") = {1}; Physical Surface("top") = {out[0]};
Physical Surface("lateral") = {out[2], out[3], out[4]};
""" + "{volume}"


@pytest.mark.parametrize("volume, message", [
    ('Physical Volume("body") = {out[1]};', r"the cells must be all 8-node hexahedra or all 4- or 10-node "
                                            r"tetrahedra \(got Prism 6\)"),
    ("", "no physical volume"),
])
def test_3d_mesh_files_that_do_not_fit_are_refused(tmp_path, volume, message):
    geo = tmp_path / "wedges.geo"
    geo.write_text(WEDGES_GEO.replace("{volume}", volume))
    path = str(fem.make_msh(geo, tmp_path / "wedges.msh"))
    with pytest.raises(ValueError, match=f"^{path}: {message}"):
        fem.read_mesh(path, dim=3)


OVERLAP_GEO = """// a face in two physical groups (as Boundary{} with -= made in gmsh 4.13: signed tags stay)
SetFactory("OpenCASCADE");
Box(1) = {0, 0, 0, 1, 1, 1};
Physical Surface("sides") = {1, 2, 3, 4};
Physical Surface("ends") = {4, 5, 6};
Physical Volume("body") = {1};
"""


def test_a_face_in_two_physical_groups_is_refused(tmp_path):
    geo = tmp_path / "overlap.geo"
    geo.write_text(OVERLAP_GEO)
    path = str(fem.make_msh(geo, tmp_path / "overlap.msh"))
    with pytest.raises(ValueError, match=f"^{path}: surface 4 is in two physical groups, sides and ends: "
                                         f"a boundary must be in one$"):
        fem.read_mesh(path, dim=3)
