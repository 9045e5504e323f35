//! Measurements on concentration fields: interface length and structure factor.

pub mod interface;
pub mod structure;
