//! Time integration: the paper's explicit Euler and the linearly-stabilised semi-implicit schemes.
//! A `TimeStepper` owns the time and step count; the driver asks it to advance up to output times.

pub mod auto;
pub mod controller;
pub mod convex_splitting;
pub mod explicit;
pub mod newton;
pub mod semi_implicit;
pub mod ternary;
mod thermal_noise;

use crate::error::{Error, Result};
use crate::scene::Scene;
pub use newton::NewtonError;
use rayon::prelude::*;

/// What one accepted step did.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepReport {
    pub dt: f64,
    /// Steps rejected (and retried smaller) before this one was accepted.
    pub rejected: u64,
    pub solver_iterations: u64,
    /// Newton iterations (convex splitting; 0 for the linear schemes).
    pub newton_iterations: u64,
    /// Nonlinear solves that ended at round-off stagnation rather than at `solver.newton_tol`.
    pub stalled_solves: u64,
}

/// Why an attempted step failed: the step control retries it smaller (adaptive steps) or ends
/// the run with the step, the time and this cause (fixed steps).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StepFailure {
    #[error(transparent)]
    Newton(#[from] NewtonError),
    /// A linear scheme's solve.
    #[error("linear solve failed: {0}")]
    Linear(crate::linsolve::SolveError),
    /// The result is not admissible (not finite, c outside (0, 1), outside the simplex).
    #[error("{0}")]
    Field(String),
}

impl From<Error> for StepFailure {
    fn from(e: Error) -> Self {
        StepFailure::Field(e.to_string())
    }
}

pub trait TimeStepper {
    fn time(&self) -> f64;
    fn steps(&self) -> u64;
    /// Advance `c` by one step that does not pass `t_stop`.
    fn step(&mut self, c: &mut [f64], t_stop: f64) -> Result<StepReport>;
    /// A short description for logs ("explicit dt = 0.001").
    fn describe(&self) -> String;
    /// Everything the next steps depend on besides `c` and the scene, for a checkpoint.
    fn save_state(&self) -> StepperState;
    /// Continue from a saved state with the field `c` it was saved with. Scratch that is a pure
    /// function of the state (the explicit parts L g(c)) is recomputed, bitwise as it was.
    fn restore_state(&mut self, state: &StepperState, c: &[f64]) -> Result<()>;
}

/// A stepper's state between two accepted steps: with the field c, enough to continue exactly as
/// the uninterrupted run would have (see `checkpoint`).
#[derive(Clone, Debug, PartialEq)]
pub enum StepperState {
    /// Forward Euler needs only the step count (t = steps · dt).
    Explicit {
        steps: u64,
    },
    SemiImplicit(SemiImplicitState),
    ConvexSplitting(ConvexSplittingState),
}

/// The convex-splitting scheme's history: the previous level, K⁺ of the last increment (the
/// H⁻¹ term of the next BDF2 step needs it), the steps and the step controller.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvexSplittingState {
    pub t: f64,
    pub steps: u64,
    pub now_dt: Option<f64>,
    pub last_dt: Option<f64>,
    pub prev_c: Vec<f64>,
    /// K⁺(c − prev_c), mean-free.
    pub d: Vec<f64>,
    pub controller: Option<controller::ControllerState>,
}

/// The semi-implicit scheme's history: the SBDF2 previous level, the steps that led to the
/// current one, the stabilisation as raised so far and the step controller.
#[derive(Clone, Debug, PartialEq)]
pub struct SemiImplicitState {
    pub t: f64,
    pub steps: u64,
    pub stabilization: f64,
    pub s_range: (f64, f64),
    pub s_fixed: bool,
    /// The step that reached the current state (`None` before the first step).
    pub now_dt: Option<f64>,
    /// The last accepted step (both half steps when adaptive).
    pub last_dt: Option<f64>,
    /// c of the level before the current one (SBDF2); meaningful when `now_dt` is set.
    pub prev_c: Vec<f64>,
    pub controller: Option<controller::ControllerState>,
}

impl StepperState {
    pub fn steps(&self) -> u64 {
        match self {
            StepperState::Explicit { steps } => *steps,
            StepperState::SemiImplicit(s) => s.steps,
            StepperState::ConvexSplitting(s) => s.steps,
        }
    }
}

/// `μ = f0'(c) − κ L c` (the paper's μ after Eq. 17); `lc` is scratch for `L c`.
pub(crate) fn chemical_potential(scene: &Scene, c: &[f64], lc: &mut [f64], mu: &mut [f64]) {
    scene.laplacian.apply(c, lc);
    let fe = &*scene.free_energy;
    let kappa = scene.kappa;
    mu.par_chunks_mut(4096)
        .zip(c.par_chunks(4096).zip(lc.par_chunks(4096)))
        .for_each(|(m, (c, lc))| {
            for ((m, &c), &lc) in m.iter_mut().zip(c).zip(lc) {
                *m = fe.df(c) - kappa * lc;
            }
        });
}

/// Smallest and largest value, or an error naming the cause if the field is not admissible.
pub(crate) fn check_field(c: &[f64], logarithmic: bool, step: u64, t: f64) -> Result<(f64, f64)> {
    let (lo, hi, nan) = c
        .par_chunks(4096)
        .map(|ch| {
            ch.iter().fold(
                (f64::INFINITY, f64::NEG_INFINITY, false),
                |(lo, hi, nan), &v| (lo.min(v), hi.max(v), nan || !v.is_finite()),
            )
        })
        .reduce(
            || (f64::INFINITY, f64::NEG_INFINITY, false),
            |a, b| (a.0.min(b.0), a.1.max(b.1), a.2 || b.2),
        );
    if nan {
        return Err(Error::Numerical {
            step,
            t,
            cause: "the concentration became NaN or infinite".into(),
        });
    }
    if logarithmic && (lo <= 0.0 || hi >= 1.0) {
        return Err(Error::Numerical {
            step,
            t,
            cause: format!("c left (0, 1) (range [{lo:.6e}, {hi:.6e}]), where the logarithmic free energy is defined"),
        });
    }
    Ok((lo, hi))
}
