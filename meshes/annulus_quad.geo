// annulus.geo in quadrilaterals (recombined triangles), for the FEM tests.
Include "annulus.geo";
Recombine Surface{1};
Mesh.RecombinationAlgorithm = 1;
