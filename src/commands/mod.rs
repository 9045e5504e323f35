//! The subcommands besides run and resume (`crate::run`): each reads or makes runs through the
//! library and returns what the command line prints or where it wrote.

pub mod accuracy;
pub mod analyze;
pub mod bench;
pub mod check;
pub mod compare;
pub mod figures;
pub mod hollow_fibre;
pub mod membrane;
pub mod phase_diagram;
