// An octant of a thick-walled sphere (Lame's problem in 3D) in 10-node tetrahedra, for the FEM
// tests: inner radius 1, outer radius 2; physical surfaces inner, outer and the symmetry planes
// x0, y0, z0. The second-order nodes lie on the spheres (a curved geometry), so the boundary is
// not the faceted one of straight-sided cells. h: the element size; order: 2 (10-node cells), or
// 1 (4-node cells, straight-sided); make_msh's numbers set them.
SetFactory("OpenCASCADE");
DefineConstant[h = 0.25, order = 2];
a = 1; b = 2; e = 1e-6;
Sphere(1) = {0, 0, 0, b, 0, Pi/2, Pi/2};
Sphere(2) = {0, 0, 0, a, 0, Pi/2, Pi/2};
BooleanDifference(3) = {Volume{1}; Delete;}{Volume{2}; Delete;};
x0() = Surface In BoundingBox{-e, -e, -e, e, b + e, b + e};
y0() = Surface In BoundingBox{-e, -e, -e, b + e, e, b + e};
z0() = Surface In BoundingBox{-e, -e, -e, b + e, b + e, e};
inner() = Surface In BoundingBox{-e, -e, -e, a + e, a + e, a + e};
// all five, then the others taken out (Boundary{} would give signed tags in gmsh 4.13, which -= keeps)
outer() = Surface In BoundingBox{-e, -e, -e, b + e, b + e, b + e};
outer() -= {x0(), y0(), z0(), inner()};
Physical Surface("inner") = {inner()};
Physical Surface("outer") = {outer()};
Physical Surface("x0") = {x0()};
Physical Surface("y0") = {y0()};
Physical Surface("z0") = {z0()};
Physical Volume("shell") = {3};
Mesh.MeshSizeMin = h;
Mesh.MeshSizeMax = h;
Mesh.ElementOrder = order;
Mesh.SecondOrderLinear = 0;
