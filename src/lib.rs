//! sphch: the Cahn–Hilliard equation on SPH particles (Hirschler et al.), with the paper's
//! explicit scheme and a linearly-stabilised semi-implicit scheme with adaptive steps.
//!
//! Data flows one way:
//! `config` (scene file) → `scene` (lattice, `neighbors`, `operators`, `model`) →
//! `integrate` (explicit, semi-implicit + `linsolve`) → `run` (diagnostics, `io`, `checkpoint`;
//! `interrupt` turns SIGINT/SIGTERM into a clean stop).
//! `memory` estimates what a scene needs from its configuration, asking `operators`, `linsolve`
//! and `integrate` for their parts (so `config` imports none of them).
//! `stability` holds the operator's stability limits and growth rates; `analysis` measures
//! patterns; `plot` draws charts and field images. `commands` holds the other subcommands:
//! check, analyze, figures, compare, accuracy and bench; `numbers` formats the quantities they
//! report.

pub mod analysis;
pub mod checkpoint;
pub mod commands;
pub mod config;
pub mod diagnostics;
pub mod error;
pub mod geometry;
pub mod integrate;
pub mod interrupt;
pub mod io;
pub mod kernel;
pub mod linsolve;
pub mod memory;
pub mod model;
pub mod neighbors;
pub mod numbers;
pub mod operators;
pub mod particle_set;
mod plot;
pub mod run;
pub mod scene;
mod stability;
mod validate;
