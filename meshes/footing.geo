// Strip footing on a plane-strain layer: the half x >= 0 of a symmetric problem
// (multiscale/problems/footing.py). Lengths in metres; B is the footing width.
// Physical curves name the boundaries the problem refers to; the mesh is refined
// towards the footing (finest at its edge, where the strain concentrates).
B = 1.0;          // footing width (the mesh holds x in [0, B/2] of it)
L = 5.0 * B;      // half-width of the layer (Prandtl's mechanism for phi = 30 deg reaches 4.8 B)
D = 2.5 * B;      // depth of the layer (the mechanism for phi = 30 deg reaches 1.6 B)
h_fine = 0.1 * B; // element size at the footing
h_far = 0.8 * B;  // element size far from it

Point(1) = {0, 0, 0, h_fine};
Point(2) = {B / 2, 0, 0, h_fine};
Point(3) = {L, 0, 0, h_far};
Point(4) = {L, -D, 0, h_far};
Point(5) = {0, -D, 0, h_far};
Line(1) = {1, 2};  // under the footing
Line(2) = {2, 3};  // free surface (surcharge)
Line(3) = {3, 4};  // far side
Line(4) = {4, 5};  // base
Line(5) = {5, 1};  // symmetry axis
Curve Loop(1) = {1, 2, 3, 4, 5};
Plane Surface(1) = {1};

Field[1] = Distance;
Field[1].CurvesList = {1};
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].SizeMin = h_fine;
Field[2].SizeMax = h_far;
Field[2].DistMin = 0.25 * B;
Field[2].DistMax = 3.0 * B;
Background Field = 2;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.Algorithm = 6;  // Frontal-Delaunay: well-shaped triangles

Physical Curve("footing") = {1};
Physical Curve("surface") = {2};
Physical Curve("side") = {3};
Physical Curve("base") = {4};
Physical Curve("symmetry") = {5};
Physical Surface("soil") = {1};
