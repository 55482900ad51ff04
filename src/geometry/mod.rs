//! Spheres in a box: packings and their files ([`packing`]; LAMMPS dumps, [`lammps`]; packing-generation's
//! `.xyzd`, [`xyzd`]), the neighbour grid ([`grid`]), overlap and contact diagnostics ([`contacts`]), the
//! tessellated sphere surface ([`tessellation`]) and the convex polyhedra of angular grains
//! ([`polyhedron`]) with their polygon sections ([`polygon`]).

pub mod contacts;
pub mod grid;
pub mod interface;
pub mod lammps;
pub mod packing;
pub mod polygon;
pub mod polyhedron;
pub mod tessellation;
pub mod xyzd;
