//! Measurements on concentration fields: interface length (iso-line and Canny edges) and, in
//! 3D, isosurface area, structure factor, the power-law fit of the coarsening regime, the
//! difference between two runs, the structure of a phase-inversion membrane (skin, pores) and
//! the percolation of a phase through a film; and the SPH interpolation of particles that are
//! not a lattice onto an image grid.

pub mod canny;
pub mod coarsening;
pub mod difference;
pub mod fit;
pub mod interface;
pub mod interpolate;
pub mod isosurface;
pub mod membrane;
pub mod percolation;
pub mod structure;
