//! Measurements on concentration fields: interface length (iso-line and Canny edges), structure
//! factor, the power-law fit of the coarsening regime, the difference between two runs, and the
//! structure of a phase-inversion membrane (skin, pores, percolation).

pub mod canny;
pub mod coarsening;
pub mod difference;
pub mod fit;
pub mod interface;
pub mod isosurface;
pub mod membrane;
pub mod structure;
