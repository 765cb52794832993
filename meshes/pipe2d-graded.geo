// pipe2d-graded.geo -- the 2D pipe of pipe2d.geo (same geometry, same physical groups), meshed
// unstructured with the element size graded towards the inlet corners (0, +-H/2), where the
// inlet's pressure traction meets the wall: size h*d/dg at distance d < dg from a corner (the
// geometric grading of corner singularities), down to h*gmin; h in the lumen, hs/nwmin in the wall
// (nwmin = 0.2/h, as scripts/h-convergence sets it, gives h/2 there for every h).
// Used by the spatial-accuracy study (docs/verification.md §12); every size scales with h, so
// halving h gives a similar (not nested) mesh.
//   gmsh -2 -setnumber h 0.05 -setnumber nwmin 4 pipe2d-graded.geo
SetFactory("Built-in");

DefineConstant[
  L  = {6.0, Name "Parameters/L (pipe length)"},
  H  = {1.0, Name "Parameters/H (lumen width)"},
  hs = {0.1, Name "Parameters/hs (wall thickness)"},
  h  = {0.1, Name "Parameters/h (mesh size)"},
  nwmin = {2, Name "Parameters/nwmin (element layers across the wall: wall size hs/nwmin)"},
  dg = {0.5, Name "Parameters/dg (radius of the graded zone around each inlet corner)"},
  gmin = {0.0625, Name "Parameters/gmin (smallest size at a corner, relative to h)"},
  mshver = {4.1, Name "Parameters/mshver (msh file version: 4.1 or 2.2)"}
];

yb = -H/2 - hs; ybi = -H/2; yti = H/2; yt = H/2 + hs;
Point(1) = {0, yb,  0, h};
Point(2) = {0, ybi, 0, h};
Point(3) = {0, yti, 0, h};
Point(4) = {0, yt,  0, h};
Point(5) = {L, yb,  0, h};
Point(6) = {L, ybi, 0, h};
Point(7) = {L, yti, 0, h};
Point(8) = {L, yt,  0, h};
Line(1) = {1, 5};   // wall_outer (bottom)
Line(2) = {2, 6};   // interface  (bottom)
Line(3) = {3, 7};   // interface  (top)
Line(4) = {4, 8};   // wall_outer (top)
Line(5) = {1, 2};   // wall_end  bottom-left
Line(6) = {2, 3};   // inlet
Line(7) = {3, 4};   // wall_end  top-left
Line(8)  = {5, 6};  // wall_end  bottom-right
Line(9)  = {6, 7};  // outlet
Line(10) = {7, 8};  // wall_end  top-right
Curve Loop(1) = {1, 8, -2, -5};
Curve Loop(2) = {2, 9, -3, -6};
Curve Loop(3) = {3, 10, -4, -7};
Plane Surface(1) = {1};
Plane Surface(2) = {2};
Plane Surface(3) = {3};

// size field: min(lumen h, wall hs/nwmin, corner grading)
Field[1] = Distance;
Field[1].PointsList = {2, 3};
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].SizeMin = h * gmin;
Field[2].SizeMax = h;
Field[2].DistMin = dg * gmin;
Field[2].DistMax = dg;
Field[3] = MathEval;
Field[3].F = Sprintf("%g", hs / nwmin);
Field[4] = Restrict;
Field[4].InField = 3;
Field[4].SurfacesList = {1, 3};
Field[4].CurvesList = {1, 2, 3, 4, 5, 7, 8, 10};
Field[5] = Min;
Field[5].FieldsList = {2, 4};
Background Field = 5;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;

Physical Surface("fluid", 1) = {2};
Physical Surface("wall", 2)  = {1, 3};
Physical Surface("wall_lower", 3) = {1};
Physical Surface("wall_upper", 4) = {3};
Physical Curve("interface", 11)  = {2, 3};
Physical Curve("inlet", 12)      = {6};
Physical Curve("outlet", 13)     = {9};
Physical Curve("wall_outer", 14) = {1, 4};
Physical Curve("wall_ends", 15)  = {5, 7, 8, 10};

Mesh.ElementOrder  = 1;
Mesh.RecombineAll  = 0;
Mesh.MshFileVersion = mshver;
Mesh.SaveAll = 0;
