//! Measurements on concentration fields: interface length (iso-line and Canny edges), structure
//! factor, and the power-law fit of the coarsening regime.

pub mod canny;
pub mod coarsening;
pub mod fit;
pub mod interface;
pub mod structure;
