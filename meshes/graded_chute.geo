// A chute mesh for chutefem, made in gmsh: `gmsh -2 graded_chute.geo -o graded_chute.msh`,
// then run a case on it with `numerics.mesh: ../meshes/graded_chute.msh` (a path relative to
// the case file) or `--set numerics.mesh=meshes/graded_chute.msh` (relative to where you are).
// The domain is the mapped one: x along the chute in [0, L], xi = y/h(x) across the layer in
// [0, 1]. The cells must be quadrilaterals aligned in columns: a transfinite surface, recombined.
L = 1000;         // chute.length of the case (grain diameters); must match it
nx = 250;         // cells along the chute
nxi = 50;         // cells across the layer
g_inlet = 10;     // outlet-most over inlet-most cell length (the inlet profiles adjust quickly)
g_surface = 10;   // base-most over surface-most cell height (the free-surface layer of f)

Point(1) = {0, 0, 0};
Point(2) = {L, 0, 0};
Point(3) = {L, 1, 0};
Point(4) = {0, 1, 0};
Line(1) = {1, 2};  // base, downstream
Line(2) = {2, 3};  // outlet, upwards
Line(3) = {3, 4};  // free surface, upstream
Line(4) = {4, 1};  // inlet, downwards
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};

// geometric progressions; opposite curves run in opposite directions, so their ratios are inverse
p = g_inlet^(1 / (nx - 1));
q = g_surface^(-1 / (nxi - 1));
Transfinite Curve {1} = nx + 1 Using Progression p;
Transfinite Curve {3} = nx + 1 Using Progression 1 / p;
Transfinite Curve {2} = nxi + 1 Using Progression q;
Transfinite Curve {4} = nxi + 1 Using Progression 1 / q;
Transfinite Surface {1} = {1, 2, 3, 4};
Recombine Surface {1};

// the boundary tags chutefem uses (its own meshes carry the same; it also finds them by position)
Physical Surface("domain", 1) = {1};
Physical Curve("inlet", 1) = {4};
Physical Curve("base", 2) = {1};
Physical Curve("outlet", 3) = {2};
Physical Curve("surface", 4) = {3};
