// A 3D tube whose file name lacks "3d": ifsi must mesh it in 3D (the dimension comes from the
// geometry, not from the name; issue 28).
Include "../../meshes/tube3d.geo";
