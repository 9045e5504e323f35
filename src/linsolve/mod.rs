//! Linear solves for the semi-implicit scheme. Every system has the form `(I − a L + b L²) x = r`
//! with a = Δt M S and b = Δt M κ (SBDF2 divides Δt by its leading coefficient), so a solver is
//! built once from L and only re-prepared when (a, b) change.

pub mod fft;
pub mod fourier_banded;
pub mod gmres;
pub mod pcg;
pub mod sparse;

use crate::config::{SolverConfig, SolverKind};
use crate::operators::Laplacian;
use crate::scene::Particles;
use fft::FftSolver;
use fourier_banded::FourierBanded;

/// Why a linear solve failed, by kind; the texts are those a failed step names (in `error.txt`)
/// or, for a solver that does not fit the scene, the bad-input message.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// The solver does not fit the operator or its parameters (refused before a run starts).
    #[error("{0}")]
    Unfit(String),
    /// Used out of order or for what it cannot do (a solve before `prepare`, work space of
    /// another size, a system it does not have).
    #[error("{0}")]
    Misuse(String),
    /// A value that is not finite: the system's coefficients, the right-hand side, an iterate.
    #[error("{0}")]
    NonFinite(String),
    /// The matrix or the recurrence broke down: not positive definite, a failed factorisation.
    #[error("{0}")]
    Breakdown(String),
    /// The solution missed its tolerance (an iterative solve ran out, a residual check failed).
    #[error("{0}")]
    Inaccurate(String),
}

impl SolveError {
    /// The same failure, its message after `prefix` (a solve that is part of a larger one).
    pub fn context(self, prefix: &str) -> SolveError {
        let with = |m: String| format!("{prefix}{m}");
        match self {
            SolveError::Unfit(m) => SolveError::Unfit(with(m)),
            SolveError::Misuse(m) => SolveError::Misuse(with(m)),
            SolveError::NonFinite(m) => SolveError::NonFinite(with(m)),
            SolveError::Breakdown(m) => SolveError::Breakdown(with(m)),
            SolveError::Inaccurate(m) => SolveError::Inaccurate(with(m)),
        }
    }
}

/// A 2×2 matrix acting on the pair of fields at a particle (the coupled systems of two fields).
pub type Mat2 = [[f64; 2]; 2];

/// What one solve cost and how well it did.
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveStats {
    pub iterations: u64,
    /// ‖A x − r‖ / ‖r‖, measured after the solve.
    pub residual: f64,
}

pub trait LinearSolver: Send {
    /// Make `I − a L + b L²` the system matrix (refactorise, or take a cached factorisation).
    fn prepare(&mut self, a: f64, b: f64) -> Result<(), SolveError>;
    /// Solve the prepared system; an error if it fails or the residual check does not pass.
    fn solve(&mut self, rhs: &[f64], x: &mut [f64]) -> Result<SolveStats, SolveError>;
    fn name(&self) -> &'static str;
    /// `x = (−L)⁺ rhs` for a mean-free `rhs`, where the solver can apply it exactly (the FFT);
    /// returns false, leaving `x` alone, where it cannot.
    fn pseudo_inverse(&mut self, _rhs: &[f64], _x: &mut [f64]) -> bool {
        false
    }
    /// Make `I − L A + L² B` the coupled system of two fields (A, B constant 2×2 matrices acting
    /// on the pair of values at each particle), where the solver diagonalises L (the FFT) and the
    /// system is well conditioned in every mode; returns false, preparing nothing, where not.
    fn prepare_coupled(&mut self, _a: Mat2, _b: Mat2) -> bool {
        false
    }
    /// Solve the prepared coupled system; `rhs` and `x` hold the two fields one after the other.
    fn solve_coupled(&mut self, _rhs: &[f64], _x: &mut [f64]) -> Result<(), SolveError> {
        Err(SolveError::Misuse(format!(
            "the {} solver has no coupled system",
            self.name()
        )))
    }
    /// `y1 = m1 x` (and `y2 = m2 x`) in one pass, where the solver diagonalises L (the FFT);
    /// returns false, leaving the outputs alone, where it does not.
    fn apply_pair(
        &mut self,
        _x: &[f64],
        _first: (Multiplier, &mut [f64]),
        _second: Option<(Multiplier, &mut [f64])>,
    ) -> bool {
        false
    }
}

/// `fft` on every line of `data`, in one share of whole `unit`s (lines or layers, `unit` values
/// each) per scratch: serially with one scratch, with one worker per share with more. Each
/// line's arithmetic is the serial one, so the results do not depend on the split.
pub(crate) fn transform_lines(
    fft: &dyn rustfft::Fft<f64>,
    data: &mut [rustfft::num_complex::Complex64],
    unit: usize,
    scratch: &mut [Vec<rustfft::num_complex::Complex64>],
) {
    use rayon::prelude::*;
    if scratch.len() == 1 {
        fft.process_with_scratch(data, &mut scratch[0]);
        return;
    }
    let units = data.len() / unit;
    let share = units.div_ceil(scratch.len().max(1)).max(1) * unit;
    data.par_chunks_mut(share)
        .zip(scratch.par_iter_mut())
        .for_each(|(d, s)| fft.process_with_scratch(d, s));
}

/// Operators that are functions of L, for `LinearSolver::apply_pair` (J the prepared system).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Multiplier {
    /// (−L)⁺.
    PseudoInverse,
    /// −L.
    MinusLaplacian,
    /// J⁻¹.
    Solve,
    /// J⁻¹ (−L).
    SolveMinusLaplacian,
}

/// The solver `solver.kind` asks for, or an error if it does not fit the scene's domain. `auto`
/// picks: sparse Cholesky on any particle set but the box's lattice; on that, FFT on a fully periodic lattice (2D or 3D), Fourier-banded on a 2D lattice with one
/// periodic axis or a 3D film (periodic x and y, free z), sparse Cholesky otherwise.
pub(crate) fn for_scene<'a>(
    scene: &'a Particles,
    solver: &SolverConfig,
) -> crate::error::Result<Box<dyn LinearSolver + 'a>> {
    let l = &scene.lattice;
    let periodic: Vec<usize> = (0..l.dim()).filter(|&a| l.is_periodic(a)).collect();
    let strip =
        (l.dim() == 2 && periodic.len() == 1).then(|| ([l.counts[0], l.counts[1]], periodic[0]));
    let film = (l.has_layer_stencils() && !l.is_periodic(2))
        .then(|| [l.counts[0], l.counts[1], l.counts[2]]);
    let bad = |e: SolveError| crate::bad_input!("key `solver.kind`: {e}");
    let kind = &solver.kind;
    let direct = || -> crate::error::Result<Box<dyn LinearSolver + 'a>> {
        Ok(Box::new(
            sparse::Direct::new(scene.laplacian.matrix()).map_err(bad)?,
        ))
    };
    if !scene.on_lattice() {
        return Ok(match kind {
            SolverKind::Fft | SolverKind::FourierBanded => {
                return Err(bad(SolveError::Unfit(
                    "\"fft\" and \"fourier_banded\" need the particles on the box's lattice (`domain.arrangement = \"lattice\"`, `domain.shape = \"box\"`); give \"direct\" or \"cg\"".into(),
                )))
            }
            SolverKind::Cg(cg) => Box::new(
                sparse::Cg::new(scene.laplacian.matrix(), cg.tol, solver.max_iterations)
                    .map_err(bad)?,
            ),
            SolverKind::Direct | SolverKind::Auto => direct()?,
        });
    }
    Ok(match (kind, strip) {
        (SolverKind::FourierBanded | SolverKind::Auto, None) if film.is_some() => {
            let counts = film.expect("matched");
            match FourierBanded::film(&scene.laplacian, counts) {
                Ok(s) => Box::new(s),
                // The stepper's description names the solver that runs.
                Err(_) if *kind == SolverKind::Auto => direct()?,
                Err(e) => return Err(bad(e)),
            }
        }
        (SolverKind::Fft | SolverKind::Auto, _) if l.fully_periodic() => Box::new(
            FftSolver::lattice(&scene.laplacian, &scene.stencil, &l.counts, l.spacing),
        ),
        (SolverKind::Fft, _) => {
            return Err(bad(SolveError::Unfit(
                "\"fft\" needs a fully periodic domain (every `domain.boundary` entry \"periodic\")"
                    .into(),
            )))
        }
        (SolverKind::FourierBanded | SolverKind::Auto, Some((counts, axis))) => {
            match FourierBanded::new(&scene.laplacian, counts, axis) {
                Ok(s) => Box::new(s),
                // The stepper's description names the solver that runs.
                Err(_) if *kind == SolverKind::Auto => direct()?,
                Err(e) => return Err(bad(e)),
            }
        }
        (SolverKind::FourierBanded, None) => {
            return Err(bad(SolveError::Unfit(
                "\"fourier_banded\" needs a 2D domain with exactly one periodic axis, or a 3D film periodic along x and y and free along z".into(),
            )))
        }
        (SolverKind::Direct | SolverKind::Auto, _) => direct()?,
        (SolverKind::Cg(cg), _) => Box::new(
            sparse::Cg::new(scene.laplacian.matrix(), cg.tol, solver.max_iterations).map_err(bad)?,
        ),
    })
}

/// Whether `auto` picks the Fourier-banded solver for this domain: a 2D strip (one periodic
/// axis) or a 3D film (periodic x and y, free z).
fn banded_domain(domain: &crate::config::Domain) -> bool {
    use crate::geometry::Boundary;
    let periodic = |a: usize| domain.boundary[a] == Boundary::Periodic;
    match domain.dim() {
        2 => periodic(0) != periodic(1),
        3 => periodic(0) && periodic(1) && !periodic(2),
        _ => false,
    }
}

/// Whether [`for_scene`] would factorise a sparse matrix for this domain and `kind` (for the
/// memory estimate): the transform solvers and CG do not.
pub(crate) fn factorises(domain: &crate::config::Domain, kind: &SolverKind) -> bool {
    let fully_periodic = domain
        .boundary
        .iter()
        .all(|b| *b == crate::geometry::Boundary::Periodic);
    match kind {
        SolverKind::Direct => true,
        SolverKind::Fft | SolverKind::FourierBanded | SolverKind::Cg(_) => false,
        SolverKind::Auto => !domain.is_lattice() || (!fully_periodic && !banded_domain(domain)),
    }
}

/// Whether [`for_scene`] would build the Fourier-banded solver (for the memory estimate: its
/// cached mode factors are the largest thing it holds).
pub(crate) fn fourier_banded(domain: &crate::config::Domain, kind: &SolverKind) -> bool {
    matches!(kind, SolverKind::FourierBanded | SolverKind::Auto)
        && domain.is_lattice()
        && banded_domain(domain)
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
    pub(crate) fn prepared(&mut self) {
        self.due = self.prepares < Self::FIRST || self.prepares.is_multiple_of(Self::EVERY);
        self.prepares += 1;
    }

    /// The stats of a direct solve of `(I − a L + b L²) x = rhs`, with the residual measured
    /// through `l` (and an error naming `solver` if it exceeds 1e-10) when this solve is checked.
    pub(crate) fn stats(
        &mut self,
        l: &Laplacian,
        ab: (f64, f64),
        rhs: &[f64],
        x: &[f64],
        work: &mut [Vec<f64>; 2],
        solver: &str,
    ) -> Result<SolveStats, SolveError> {
        let mut stats = SolveStats {
            iterations: 0,
            residual: f64::NAN,
        };
        if std::mem::take(&mut self.due) {
            stats.residual = residual(l, ab, rhs, x, work);
            if stats.residual.is_nan() || stats.residual >= 1e-10 {
                return Err(SolveError::Inaccurate(format!(
                    "{solver} solve residual {:.3e} exceeds 1e-10",
                    stats.residual
                )));
            }
        }
        Ok(stats)
    }
}

/// `‖(I − a L + b L²) x − r‖ / ‖r‖` through the operator itself.
pub fn residual(
    l: &Laplacian,
    (a, b): (f64, f64),
    rhs: &[f64],
    x: &[f64],
    work: &mut [Vec<f64>; 2],
) -> f64 {
    let [lx, llx] = work;
    l.apply(x, lx);
    l.apply(lx, llx);
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..x.len() {
        let r = x[i] - a * lx[i] + b * llx[i] - rhs[i];
        num += r * r;
        den += rhs[i] * rhs[i];
    }
    (num / den.max(f64::MIN_POSITIVE)).sqrt()
}
