// A cylindrical triaxial specimen in hexahedra (an O-grid: a square core and four curved blocks,
// extruded in layers): diameter 50 mm, height 100 mm, axis z, the bottom at z = 0 centred on the
// origin; physical surfaces bottom, top, lateral, physical volume specimen. Extruded, every
// section is the same polygon: the specimen is a prism, and smooth platens give the homogeneous
// state. n (even): cells along each side of the core and along each quarter of the circumference,
// so the bottom centre and (r, 0, 0) are vertices (what smooth platens hold); m: cells across the
// ring; layers: cells along the axis.
DefineConstant[n = 4, m = 2, layers = 16];
r = 0.025; height = 0.1; s = 0.35 * r; c = r / Sqrt(2);
Point(1) = {0, 0, 0};
Point(2) = {s, -s, 0}; Point(3) = {s, s, 0}; Point(4) = {-s, s, 0}; Point(5) = {-s, -s, 0};
Point(6) = {c, -c, 0}; Point(7) = {c, c, 0}; Point(8) = {-c, c, 0}; Point(9) = {-c, -c, 0};
Line(1) = {2, 3}; Line(2) = {3, 4}; Line(3) = {4, 5}; Line(4) = {5, 2};    // the core
Circle(5) = {6, 1, 7}; Circle(6) = {7, 1, 8}; Circle(7) = {8, 1, 9}; Circle(8) = {9, 1, 6};
Line(9) = {2, 6}; Line(10) = {3, 7}; Line(11) = {4, 8}; Line(12) = {5, 9};  // radial
Curve Loop(1) = {1, 2, 3, 4}; Plane Surface(1) = {1};
Curve Loop(2) = {9, 5, -10, -1}; Plane Surface(2) = {2};
Curve Loop(3) = {10, 6, -11, -2}; Plane Surface(3) = {3};
Curve Loop(4) = {11, 7, -12, -3}; Plane Surface(4) = {4};
Curve Loop(5) = {12, 8, -9, -4}; Plane Surface(5) = {5};
Transfinite Curve {1:8} = n + 1;
Transfinite Curve {9:12} = m + 1;
Transfinite Surface {1:5};
Recombine Surface {1:5};
out[] = Extrude {0, 0, height} { Surface{1:5}; Layers{layers}; Recombine; };
// out: per extruded surface its top, its volume, then its 4 sides (6 entries each)
Physical Surface("bottom") = {1:5};
Physical Surface("top") = {out[0], out[6], out[12], out[18], out[24]};
Physical Surface("lateral") = {out[6 + 3], out[12 + 3], out[18 + 3], out[24 + 3]};
Physical Volume("specimen") = {out[1], out[7], out[13], out[19], out[25]};
