//! Linear solves for the semi-implicit scheme. Every system has the form `(I − a L + b L²) x = r`
//! with a = Δt M S and b = Δt M κ (SBDF2 divides Δt by its leading coefficient), so a solver is
//! built once from L and only re-prepared when (a, b) change.

pub mod fft;
pub mod sparse;

/// What one solve cost and how well it did.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveStats {
    pub iterations: u64,
    /// ‖A x − r‖ / ‖r‖, measured after the solve.
    pub residual: f64,
}

pub trait LinearSolver: Send {
    /// Make `I − a L + b L²` the system matrix (refactorise, or take a cached factorisation).
    fn prepare(&mut self, a: f64, b: f64) -> Result<(), String>;
    /// Solve the prepared system; an error if it fails or the residual check does not pass.
    fn solve(&mut self, rhs: &[f64], x: &mut [f64]) -> Result<SolveStats, String>;
    fn name(&self) -> &'static str;
}
