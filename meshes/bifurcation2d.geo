// bifurcation2d.geo -- simplified 2D arterial (carotid-like) bifurcation with a
// wall layer of uniform thickness hs around the lumen. CGS units (cm).
//
// Lumen: parent branch of width D0 along +x (inlet x = 0), splitting at x = Xj
// into two symmetric daughter branches of width Dd at angles +-theta; each
// daughter bends back (concentric arcs, centreline radius Rc) to horizontal and
// ends in a vertical outlet section at x = L, centred at y = +-Yc.
// Corners are rounded: junction (radius Rj), apex (radius Ra), bends (Rc+-Dd/2).
// The wall is the exact offset of the lumen boundary by hs (same arc centres),
// meshed with a structured (transfinite) triangulation with >= nwmin layers
// across the thickness; the lumen is meshed unstructured with size h.
// Built-in kernel, explicit geometry: interface curves are shared by the fluid
// surface and the wall surfaces, so the mesh is conforming.
//
// Override e.g.: gmsh -2 -setnumber h 0.05 -setnumber theta 30 bifurcation2d.geo
SetFactory("Built-in");

DefineConstant[
  L     = {6.0,  Name "Parameters/L (total length, outlets at x=L)"},
  Xj    = {2.0,  Name "Parameters/Xj (x of parent/daughter junction)"},
  D0    = {1.0,  Name "Parameters/D0 (parent lumen width)"},
  Dd    = {0.7,  Name "Parameters/Dd (daughter lumen width)"},
  theta = {27,   Name "Parameters/theta (daughter angle, degrees)"},
  Yc    = {1.2,  Name "Parameters/Yc (outlet centre |y|)"},
  Rc    = {1.0,  Name "Parameters/Rc (daughter bend radius, centreline)"},
  Rj    = {0.5,  Name "Parameters/Rj (junction fillet radius, lumen side)"},
  Ra    = {0.2,  Name "Parameters/Ra (apex fillet radius, lumen side)"},
  hs    = {0.1,  Name "Parameters/hs (wall thickness)"},
  h     = {0.1,  Name "Parameters/h (mesh size)"},
  nwmin = {2,    Name "Parameters/nwmin (min element layers across wall)"},
  mshver = {4.1, Name "Parameters/mshver (msh file version: 4.1 or 2.2)"}
];

th = theta * Pi / 180;
ct = Cos(th); st = Sin(th);
a = D0 / 2; b = Dd / 2;
// unit direction of the upper daughter and its left normal
dx = ct; dy = st; nx = -st; ny = ct;

// upper daughter centreline passes through Q0 = K - b*n, K = (Xj, a)
q0x = Xj - b*nx; q0y = a - b*ny;
// inner edge (offset -b from centreline) passes through Qi = K - 2b*n
qix = Xj - 2*b*nx; qiy = a - 2*b*ny;

// junction fillet centre (outside the lumen)
xcj = Xj - Rj * Tan(th/2); ycj = a + Rj;
// bend centre C1 = (x1, Yc - Rc): signed distance -Rc from centreline
y1 = Yc - Rc;
x1 = q0x + ((y1 - q0y)*ct + Rc) / st;
// apex fillet centre on the axis: signed distance -Ra from inner edge
xa = qix + (Ra - qiy*ct) / st;

// sanity checks
If (Ra <= hs || Rj <= hs || Rc - b - hs <= 0)
  Error("bifurcation2d: need Ra > hs, Rj > hs, Rc > Dd/2 + hs");
EndIf
If (Yc - b - hs <= 0.05 || x1 >= L - h || Xj - Rj*Tan(th/2) <= h)
  Error("bifurcation2d: inconsistent parameters (Yc, L, Xj)");
EndIf
// order along the outer and inner oblique edges (projection on d)
sJ  = (xcj - Rj*nx)*dx + (ycj - Rj*ny)*dy;
sBo = (x1 + (Rc+b)*nx)*dx + (y1 + (Rc+b)*ny)*dy;
sA  = (xa + Ra*nx)*dx + (Ra*ny)*dy;
sBi = (x1 + (Rc-b)*nx)*dx + (y1 + (Rc-b)*ny)*dy;
If (sBo <= sJ + 0.01 || sBi <= sA + 0.01)
  Error("bifurcation2d: daughter too short for the fillets (increase Yc or decrease Rc)");
EndIf

// number of element layers across the wall
nw = Ceil(hs / h - 1e-9);
If (nw < nwmin)
  nw = nwmin;
EndIf

// ---------------------------------------------------------------- points
// sgn = +1 upper half (tags p), sgn = -1 lower half (tags p + 100)
For k In {0:1}
  sg = 1 - 2*k; o = 100*k;
  // lumen boundary
  Point(o+1)  = {0,              sg*a,                      0, h};
  Point(o+2)  = {xcj,            sg*a,                      0, h};
  Point(o+3)  = {xcj,            sg*ycj,                    0, h};  // junction centre
  Point(o+4)  = {xcj - Rj*nx,    sg*(ycj - Rj*ny),          0, h};
  Point(o+5)  = {x1 + (Rc+b)*nx, sg*(y1 + (Rc+b)*ny),       0, h};
  Point(o+6)  = {x1,             sg*y1,                     0, h};  // bend centre
  Point(o+7)  = {x1,             sg*(Yc + b),               0, h};
  Point(o+8)  = {L,              sg*(Yc + b),               0, h};
  Point(o+9)  = {L,              sg*(Yc - b),               0, h};
  Point(o+10) = {x1,             sg*(Yc - b),               0, h};
  Point(o+11) = {x1 + (Rc-b)*nx, sg*(y1 + (Rc-b)*ny),       0, h};
  Point(o+12) = {xa + Ra*nx,     sg*(Ra*ny),                0, h};
  // outer wall boundary (offset by hs, same centres)
  Point(o+21) = {0,                     sg*(a + hs),                0, h};
  Point(o+22) = {xcj,                   sg*(a + hs),                0, h};
  Point(o+24) = {xcj - (Rj-hs)*nx,      sg*(ycj - (Rj-hs)*ny),      0, h};
  Point(o+25) = {x1 + (Rc+b+hs)*nx,     sg*(y1 + (Rc+b+hs)*ny),     0, h};
  Point(o+27) = {x1,                    sg*(Yc + b + hs),           0, h};
  Point(o+28) = {L,                     sg*(Yc + b + hs),           0, h};
  Point(o+29) = {L,                     sg*(Yc - b - hs),           0, h};
  Point(o+30) = {x1,                    sg*(Yc - b - hs),           0, h};
  Point(o+31) = {x1 + (Rc-b-hs)*nx,     sg*(y1 + (Rc-b-hs)*ny),     0, h};
  Point(o+32) = {xa + (Ra-hs)*nx,       sg*((Ra-hs)*ny),            0, h};
EndFor
Point(13) = {xa, 0, 0, h};  // apex centre

// ---------------------------------------------------------------- curves
For k In {0:1}
  o = 100*k;
  // lumen boundary (interface), from inlet corner to outlet, and back to apex
  Line(o+1)   = {o+1, o+2};
  Circle(o+2) = {o+2, o+3, o+4};
  Line(o+3)   = {o+4, o+5};
  Circle(o+4) = {o+5, o+6, o+7};
  Line(o+5)   = {o+7, o+8};
  Line(o+6)   = {o+8, o+9};           // outlet section
  Line(o+7)   = {o+9, o+10};
  Circle(o+8) = {o+10, o+6, o+11};
  Line(o+9)   = {o+11, o+12};
  // outer wall boundary
  Line(o+21)   = {o+21, o+22};
  Circle(o+22) = {o+22, o+3, o+24};
  Line(o+23)   = {o+24, o+25};
  Circle(o+24) = {o+25, o+6, o+27};
  Line(o+25)   = {o+27, o+28};
  Line(o+27)   = {o+29, o+30};
  Circle(o+28) = {o+30, o+6, o+31};
  Line(o+29)   = {o+31, o+32};
  // wall end sections
  Line(o+41) = {o+1, o+21};           // at inlet
  Line(o+42) = {o+8, o+28};           // at outlet, outer side
  Line(o+43) = {o+29, o+9};           // at outlet, apex side
EndFor
Circle(10) = {12, 13, 112};           // apex arc (lumen)
Circle(30) = {32, 13, 132};           // apex arc (outer wall)
Line(20)   = {101, 1};                // inlet section

// ---------------------------------------------------------------- surfaces
Curve Loop(1) = {20, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10,
                 -109, -108, -107, -106, -105, -104, -103, -102, -101};
Plane Surface(1) = {1};                                    // lumen
Curve Loop(2) = {41, 21, 22, 23, 24, 25, -42, -5, -4, -3, -2, -1};
Plane Surface(2) = {2};                                    // upper wall
Curve Loop(3) = {7, 8, 9, 10, -109, -108, -107, -143, 127, 128, 129,
                 -30, -29, -28, -27, 43};
Plane Surface(3) = {3};                                    // apex wall
Curve Loop(4) = {101, 102, 103, 104, 105, 142, -125, -124, -123, -122, -121, -141};
Plane Surface(4) = {4};                                    // lower wall

// ---------------------------------------------------------------- mesh sizes
// lengths of the lumen-side curves (upper half; lower half is symmetric)
len[] = {};
len[1]  = xcj;
len[2]  = Rj * th;
len[3]  = sBo - sJ;
len[4]  = (Rc + b) * th;
len[5]  = L - x1;
len[7]  = L - x1;
len[8]  = (Rc - b) * th;
len[9]  = sBi - sA;
len[10] = Ra * (Pi - 2*th);
For i In {1:10}
  If (i != 6)
    n = Ceil(len[i] / h - 1e-9);
    If (n < 1)
      n = 1;
    EndIf
    If (i == 10)
      Transfinite Curve {10, 30} = n + 1;
    Else
      Transfinite Curve {i, 20+i, 100+i, 120+i} = n + 1;
    EndIf
  EndIf
EndFor
Transfinite Curve {41, 42, 43, 141, 142, 143} = nw + 1;
Transfinite Surface {2} = {1, 21, 28, 8} Alternate;
Transfinite Surface {3} = {9, 29, 129, 109} Alternate;
Transfinite Surface {4} = {101, 108, 128, 121} Alternate;

// ---------------------------------------------------------------- physical groups
Physical Surface("fluid", 1) = {1};
Physical Surface("wall", 2)  = {2, 3, 4};
Physical Curve("interface", 11)  = {1, 2, 3, 4, 5, 7, 8, 9, 10,
                                    101, 102, 103, 104, 105, 107, 108, 109};
Physical Curve("inlet", 12)      = {20};
Physical Curve("outlet1", 13)    = {6};     // upper daughter (y > 0)
Physical Curve("outlet2", 14)    = {106};   // lower daughter (y < 0)
Physical Curve("wall_outer", 15) = {21, 22, 23, 24, 25, 27, 28, 29, 30,
                                    121, 122, 123, 124, 125, 127, 128, 129};
Physical Curve("wall_ends", 16)  = {41, 42, 43, 141, 142, 143};

// surfaces 1, 2, 4 come out clockwise from the point-by-point construction: orient every cell
// counter-clockwise (PETSc integrates with the signed Jacobian determinant)
ReverseMesh Surface{1, 2, 4};
Mesh.ElementOrder   = 1;
Mesh.RecombineAll   = 0;
Mesh.MshFileVersion = mshver;
Mesh.SaveAll        = 0;
