// The paper's pipe with every cell oriented clockwise: ifsi must refuse it with a clear error.
Include "../../meshes/pipe2d.geo";
ReverseMesh Surface{:};
