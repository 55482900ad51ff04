//! The physics and the estimators, free of scene files (the shape library alone reads its `[shape]` table): size distributions ([`psd`]) and the jamming
//! fraction they predict ([`jamming`]), stereology of
//! serial sections ([`stereology`]), radial profiles and random sections around a grain ([`radial`]), the concentric-sphere hydration model ([`hydration`]) and its voxel
//! microstructure ([`microstructure`]), the packing as a VCCTL/CEMHYD3D voxel image ([`vcctl`]), and the particles'
//! shapes ([`shape`]).

pub mod hydration;
pub mod jamming;
pub mod microstructure;
pub mod phase_profile;
pub mod psd;
pub mod radial;
pub mod shape;
pub mod stereology;
pub mod vcctl;
