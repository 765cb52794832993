// pipe2d.geo -- 2D pipe (Perego-Veneziani-Vergara FSI benchmark), CGS units (cm).
//   fluid : (0,L) x (-0.5, 0.5)
//   wall  : (0,L) x (0.5, 0.5+hs)  and  (0,L) x (-0.5-hs, -0.5)
// Structured (transfinite) conforming triangulation; the fluid/wall
// interface curves y = +-0.5 are shared by fluid and wall surfaces.
// Override parameters with e.g.  gmsh -2 -setnumber h 0.05 -setnumber L 30 pipe2d.geo
SetFactory("Built-in");

DefineConstant[
  L  = {6.0, Name "Parameters/L (pipe length)"},
  H  = {1.0, Name "Parameters/H (lumen width)"},
  hs = {0.1, Name "Parameters/hs (wall thickness)"},
  h  = {0.1, Name "Parameters/h (mesh size)"},
  nwmin = {2, Name "Parameters/nwmin (min element layers across wall)"},
  mshver = {4.1, Name "Parameters/mshver (msh file version: 4.1 or 2.2)"}
];

// number of element intervals
nx = Ceil(L / h - 1e-9);
ny = Ceil(H / h - 1e-9);
nw = Ceil(hs / h - 1e-9);
If (nw < nwmin)
  nw = nwmin;
EndIf
// keep ny even so a node lies on y = 0 (symmetric mesh)
If (ny % 2 == 1)
  ny = ny + 1;
EndIf

yb = -H/2 - hs; ybi = -H/2; yti = H/2; yt = H/2 + hs;

// points: column x=0 (1..4), column x=L (5..8), bottom to top
Point(1) = {0, yb,  0, h};
Point(2) = {0, ybi, 0, h};
Point(3) = {0, yti, 0, h};
Point(4) = {0, yt,  0, h};
Point(5) = {L, yb,  0, h};
Point(6) = {L, ybi, 0, h};
Point(7) = {L, yti, 0, h};
Point(8) = {L, yt,  0, h};

// horizontal lines (left -> right)
Line(1) = {1, 5};   // y = -(H/2+hs)  wall_outer (bottom)
Line(2) = {2, 6};   // y = -H/2       interface  (bottom)
Line(3) = {3, 7};   // y = +H/2       interface  (top)
Line(4) = {4, 8};   // y = +(H/2+hs)  wall_outer (top)
// vertical lines at x = 0 (bottom -> top)
Line(5) = {1, 2};   // wall_end  bottom-left
Line(6) = {2, 3};   // inlet
Line(7) = {3, 4};   // wall_end  top-left
// vertical lines at x = L (bottom -> top)
Line(8)  = {5, 6};  // wall_end  bottom-right
Line(9)  = {6, 7};  // outlet
Line(10) = {7, 8};  // wall_end  top-right

Curve Loop(1) = {1, 8, -2, -5};   // bottom wall
Curve Loop(2) = {2, 9, -3, -6};   // fluid
Curve Loop(3) = {3, 10, -4, -7};  // top wall
Plane Surface(1) = {1};
Plane Surface(2) = {2};
Plane Surface(3) = {3};

Transfinite Curve {1, 2, 3, 4} = nx + 1;
Transfinite Curve {6, 9}       = ny + 1;
Transfinite Curve {5, 7, 8, 10} = nw + 1;
Transfinite Surface {1} = {1, 5, 6, 2} Alternate;
Transfinite Surface {2} = {2, 6, 7, 3} Alternate;
Transfinite Surface {3} = {3, 7, 8, 4} Alternate;

Physical Surface("fluid", 1) = {2};
Physical Surface("wall", 2)  = {1, 3};
// the two strips as their own groups (per-group stiffness, e.g. -E_param groups)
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
