// tube3d.geo -- small 3D straight tube with a wall layer. CGS units (cm).
//   fluid : lumen cylinder of radius R, axis along x, 0 < x < L
//   wall  : annulus R < r < R + hs, 0 < x < L
// Two meshing modes (both give first-order tetrahedra, conforming at the
// fluid/wall interface r = R, same physical names and tags):
//   structured = 1 (default): built-in kernel. The cross-section at x = 0 is
//     meshed in 2D (unstructured disk of size ~h, structured annulus with
//     >= nwmin layers across hs) and extruded along x with Layers (each prism
//     is split into 3 tetrahedra by gmsh). Few tets, >= 2 layers in the wall.
//   structured = 0: OpenCASCADE Cylinder + BooleanFragments, fully
//     unstructured; mesh size h in the lumen and hwall in the wall (a
//     Distance/Threshold field). hwall = hs/2 gives ~2 layers but many tets.
// wall = 0: the lumen alone (the membrane wall model: Σ is the lumen's lateral surface, no wall
//   groups), in either mode (structured = 0: an unstructured surface mesh of Σ, size h).
// Override e.g.: gmsh -3 -setnumber h 0.1 -setnumber L 4 tube3d.geo
DefineConstant[
  L     = {2.0,  Name "Parameters/L (tube length)"},
  R     = {0.5,  Name "Parameters/R (lumen radius)"},
  hs    = {0.1,  Name "Parameters/hs (wall thickness)"},
  h     = {0.15, Name "Parameters/h (mesh size)"},
  nwmin = {2,    Name "Parameters/nwmin (min element layers across wall, structured)"},
  structured = {1, Choices{0, 1}, Name "Parameters/structured (1: extruded, 0: OCC unstructured)"},
  hwall = {0,    Name "Parameters/hwall (wall mesh size, structured = 0 only; 0 = use h)"},
  mshver = {4.1, Name "Parameters/mshver (msh file version: 4.1 or 2.2)"},
  wall  = {1,    Choices{0, 1}, Name "Parameters/wall (0: the lumen alone)"}
];

Ro = R + hs;
eps = 1e-6 * (L + Ro);

If (structured)
  SetFactory("Built-in");
  nw = Ceil(hs / h - 1e-9);
  If (nw < nwmin)
    nw = nwmin;
  EndIf
  nq = Ceil(Pi * R / 2 / h - 1e-9);     // intervals per quarter circle
  If (nq < 2)
    nq = 2;
  EndIf
  nx = Ceil(L / h - 1e-9);              // layers along the axis

  // cross-section in the plane x = 0
  Point(1) = {0, 0, 0, h};
  For k In {0:3}
    Point(2 + k) = {0, R  * Cos(k*Pi/2), R  * Sin(k*Pi/2), h};
    Point(6 + k) = {0, Ro * Cos(k*Pi/2), Ro * Sin(k*Pi/2), h};
  EndFor
  For k In {0:3}
    k1 = (k + 1) % 4;
    Circle(1 + k) = {2 + k, 1, 2 + k1};   // inner (interface) arcs
    Circle(5 + k) = {6 + k, 1, 6 + k1};   // outer arcs
    Line(9 + k)   = {2 + k, 6 + k};       // radial lines
  EndFor
  Curve Loop(1) = {1, 2, 3, 4};
  Plane Surface(1) = {1};                 // lumen cross-section
  For k In {0:3}
    k1 = (k + 1) % 4;
    Curve Loop(2 + k) = {9 + k, 5 + k, -(9 + k1), -(1 + k)};
    Plane Surface(2 + k) = {2 + k};       // wall quarter-annulus
    Transfinite Surface {2 + k} = {2 + k, 6 + k, 6 + k1, 2 + k1} Alternate;
  EndFor
  Transfinite Curve {1:8} = nq + 1;
  Transfinite Curve {9:12} = nw + 1;

  If (wall)
    ex[] = Extrude {L, 0, 0} { Surface{1:5}; Layers{nx}; };
  Else
    Delete { Surface{2:5}; }
    ex[] = Extrude {L, 0, 0} { Surface{1}; Layers{nx}; };
  EndIf
  // ex[] = for each input surface: top surface, volume, lateral surfaces
  //   surface 1 (4 curves) -> 6 entries, surfaces 2..5 (4 curves each) -> 6 entries
  fluidTop = ex[0];  fluidVol = ex[1];
  iface[] = ex[{2:5}];
  Physical Volume("fluid", 1) = {fluidVol};
  Physical Surface("interface", 11)  = {iface[]};
  Physical Surface("inlet", 12)      = {1};
  Physical Surface("outlet", 13)     = {fluidTop};
  If (wall)
    wallTop[] = {}; wallVol[] = {}; wallOuter[] = {};
    For k In {0:3}
      b = 6 + 6*k;
      // lateral order follows the curve loop {radial, outer, -radial, -inner}
      wallTop[] += ex[b];  wallVol[] += ex[b + 1];  wallOuter[] += ex[b + 3];
    EndFor
    Physical Volume("wall", 2)  = {wallVol[]};
    Physical Surface("wall_outer", 14) = {wallOuter[]};
    Physical Surface("wall_ends", 15)  = {2:5, wallTop[]};
  EndIf
ElseIf (!wall)
  SetFactory("OpenCASCADE");
  Cylinder(1) = {0, 0, 0, L, 0, 0, R};
  sInF[]  = Surface In BoundingBox {-eps, -R-eps, -R-eps, eps, R+eps, R+eps};
  sOutF[] = Surface In BoundingBox {L-eps, -R-eps, -R-eps, L+eps, R+eps, R+eps};
  sAll[] = Surface "*";
  sIface[] = sAll[];
  sIface[] -= sInF[];
  sIface[] -= sOutF[];
  Physical Volume("fluid", 1) = {1};
  Physical Surface("interface", 11)  = {sIface[]};
  Physical Surface("inlet", 12)      = {sInF[]};
  Physical Surface("outlet", 13)     = {sOutF[]};
  Mesh.MeshSizeMax = h;
Else
  SetFactory("OpenCASCADE");
  Cylinder(1) = {0, 0, 0, L, 0, 0, R};
  Cylinder(2) = {0, 0, 0, L, 0, 0, Ro};
  BooleanFragments{ Volume{1, 2}; Delete; }{}
  vf[] = Volume In BoundingBox {-eps, -R-eps, -R-eps, L+eps, R+eps, R+eps};
  vall[] = Volume "*";
  vw[] = vall[];
  vw[] -= vf[];
  sIn[]  = Surface In BoundingBox {-eps, -Ro-eps, -Ro-eps, eps, Ro+eps, Ro+eps};
  sOut[] = Surface In BoundingBox {L-eps, -Ro-eps, -Ro-eps, L+eps, Ro+eps, Ro+eps};
  sInF[]  = Surface In BoundingBox {-eps, -R-eps, -R-eps, eps, R+eps, R+eps};
  sOutF[] = Surface In BoundingBox {L-eps, -R-eps, -R-eps, L+eps, R+eps, R+eps};
  sR[] = Surface In BoundingBox {-eps, -R-eps, -R-eps, L+eps, R+eps, R+eps};
  sIface[] = sR[];
  sIface[] -= sInF[];
  sIface[] -= sOutF[];
  sEnds[] = sIn[];
  sEnds[] += sOut[];
  sEnds[] -= sInF[];
  sEnds[] -= sOutF[];
  sAll[] = Surface "*";
  sOuter[] = sAll[];
  sOuter[] -= sR[];
  sOuter[] -= sEnds[];

  Physical Volume("fluid", 1) = {vf[]};
  Physical Volume("wall", 2)  = {vw[]};
  Physical Surface("interface", 11)  = {sIface[]};
  Physical Surface("inlet", 12)      = {sInF[]};
  Physical Surface("outlet", 13)     = {sOutF[]};
  Physical Surface("wall_outer", 14) = {sOuter[]};
  Physical Surface("wall_ends", 15)  = {sEnds[]};

  Field[1] = Distance;
  Field[1].SurfacesList = {sIface[]};
  Field[2] = Threshold;
  Field[2].InField = 1;
  If (hwall <= 0)
    hwall = h;
  EndIf
  Field[2].SizeMin = hwall;
  Field[2].SizeMax = h;
  Field[2].DistMin = hs;
  Field[2].DistMax = hs + 2*h;
  Background Field = 2;
  Mesh.MeshSizeFromPoints = 0;
  Mesh.MeshSizeExtendFromBoundary = 0;
  Mesh.MeshSizeFromCurvature = 0;
EndIf

Mesh.ElementOrder   = 1;
Mesh.RecombineAll   = 0;
Mesh.MshFileVersion = mshver;
Mesh.SaveAll        = 0;
