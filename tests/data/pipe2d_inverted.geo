// The paper's pipe with every cell oriented clockwise: ifsi reorients the cells on read (mesh_vessel test).
Include "../../meshes/pipe2d.geo";
ReverseMesh Surface{:};
