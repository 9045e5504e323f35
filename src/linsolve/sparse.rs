//! TEMPORARY placeholder until the faer-based solvers land.
use super::{LinearSolver, SolveStats};
use nalgebra_sparse::CsrMatrix;
pub struct Direct;
pub struct Cg;
impl Direct { pub fn new(_l: &CsrMatrix<f64>) -> Result<Direct, String> { Err("direct solver not built yet".into()) } }
impl Cg { pub fn new(_l: &CsrMatrix<f64>, _t: f64, _m: usize) -> Result<Cg, String> { Err("cg not built yet".into()) } }
impl LinearSolver for Direct { fn prepare(&mut self, _a: f64, _b: f64) -> Result<(), String> { Ok(()) } fn solve(&mut self, _r: &[f64], _x: &mut [f64]) -> Result<SolveStats, String> { Err("no".into()) } fn name(&self) -> &'static str { "direct" } }
impl LinearSolver for Cg { fn prepare(&mut self, _a: f64, _b: f64) -> Result<(), String> { Ok(()) } fn solve(&mut self, _r: &[f64], _x: &mut [f64]) -> Result<SolveStats, String> { Err("no".into()) } fn name(&self) -> &'static str { "cg" } }
