// A quarter of a thick-walled cylinder (Lame's problem) in triangles, for the FEM tests:
// inner radius 1, outer radius 2; physical curves inner, outer, xaxis (y = 0), yaxis (x = 0).
h = 0.12;
Point(1) = {0, 0, 0, h};
Point(2) = {1, 0, 0, h};
Point(3) = {2, 0, 0, h};
Point(4) = {0, 2, 0, h};
Point(5) = {0, 1, 0, h};
Line(1) = {2, 3};
Circle(2) = {3, 1, 4};
Line(3) = {4, 5};
Circle(4) = {5, 1, 2};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
Physical Curve("xaxis") = {1};
Physical Curve("outer") = {2};
Physical Curve("yaxis") = {3};
Physical Curve("inner") = {4};
Physical Surface("ring") = {1};
