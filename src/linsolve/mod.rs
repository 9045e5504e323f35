//! Linear solves for the semi-implicit scheme. Every system has the form `(I − a L + b L²) x = r`
//! with a = Δt M S and b = Δt M κ (SBDF2 divides Δt by its leading coefficient), so a solver is
//! built once from L and only re-prepared when (a, b) change.

pub mod fft;
pub mod fourier_banded;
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

/// When an exact (transform-based) solver checks its residual through the operator: on the first
/// solve after each of the first prepares, then after every `EVERY`-th. The check costs two
/// operator products, as much as the solve itself; the structure it guards is verified when the
/// solver is built, so a sample of the systems suffices.
#[derive(Clone, Debug, Default)]
pub struct Audit {
    prepares: u64,
    due: bool,
}

impl Audit {
    const FIRST: u64 = 8;
    const EVERY: u64 = 32;

    /// A new system was prepared.
    pub fn prepared(&mut self) {
        self.due = self.prepares < Self::FIRST || self.prepares % Self::EVERY == 0;
        self.prepares += 1;
    }

    /// Whether this solve is checked (at most once per prepare).
    pub fn take(&mut self) -> bool {
        std::mem::take(&mut self.due)
    }
}
