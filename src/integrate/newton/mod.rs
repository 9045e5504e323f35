//! Damped inexact Newton–Krylov: the one nonlinear solver of every convex-splitting step (binary
//! with a constant mobility in the H⁻¹ form, binary with a variable mobility, ternary).
//!
//! A step's equation `r(x) = 0` is strictly convex's Euler–Lagrange equation, so it has one
//! solution inside the domain of the logarithms (0 < c < 1, or inside the simplex). Each iteration
//! linearises r at the iterate, solves the Newton system `J δ = −r` by a preconditioned Krylov
//! method only as far as needed (the *forcing*), and takes a damped step along a curve the problem
//! supplies, which keeps every iterate inside the domain. The problem (`NewtonProblem`) owns the
//! arithmetic: the residual, the Jacobian's product and its preconditioner, the update's size, the
//! curve and the mass constraint. The engine owns the method:
//!
//! - **Forcing.** The Krylov solve stops at a relative residual `forcing` (÷10 every
//!   `FORCING_DECADE` iterations while Newton is slow, never below `MIN_FORCING`), or at
//!   `verify_forcing` once the last update was within √tol, when the next one should already meet
//!   the tolerance and the solve only has to measure it (Eisenstat & Walker's choice of forcing
//!   terms, in its simplest form).
//! - **Convergence.** The size of an update is `max |δ_i| / (x_i (1 − x_i))`, changes within four
//!   ulps of x_i counting as zero: relative to the distance to the domain's edge, where the
//!   logarithms live. Converged when it is within `tol`; or, with `trust_contraction`, when the
//!   error it leaves, estimated from the contraction since the last whole update, is (see
//!   `NewtonOptions::converged`). Which update is measured is the problem's `TEST`.
//! - **The last update solved loosely** (`last_forcing`). In the local regime an update may be
//!   the last, which needs the Krylov solve only to within a fraction of itself: it is solved that
//!   far first, and on to the usual forcing only if it is not the last after all, the loose solve's
//!   relative residual counted in the error left.
//! - **Stagnation at round-off.** Two iterations that change nothing (an update within 16 ulps
//!   of 1), or whose whole step within √tol no longer reduces the residual by 10 %, end the solve
//!   as *stalled*: at the floor the double format sets next to c = 1. Counted, not hidden.
//! - **Failure.** More than `max_iterations`, a non-finite update, an iterate outside the domain,
//!   or no step along the curve reducing the residual (unless already within √tol): a typed
//!   `NewtonError`, which the step control turns into a smaller step or a failed run.

// Index loops over several equally long vectors read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

pub(crate) mod hm1;
pub(crate) mod mobility;
pub(crate) mod ternary;

/// Iterations after which the forcing tightens tenfold.
const FORCING_DECADE: u64 = 6;
/// The tightest forcing.
const MIN_FORCING: f64 = 1e-10;
/// The largest update (in the convergence measure) after which the contraction is trusted to
/// estimate the error left: half of every unknown's distance x (1 − x) to the domain's edge.
const LOCAL: f64 = 0.5;

/// How a damped inexact Newton–Krylov solve runs; `solver.newton_tol` and
/// `solver.max_iterations` set the first two, the rest are the method's defaults per Krylov
/// solver (`for_cg`, `for_gmres`; the measurements behind them are in `results/newton-engine/`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonOptions {
    /// Converged when the update's size (see the module doc) is within this.
    pub tol: f64,
    /// Krylov iterations a Newton system may take.
    pub max_krylov: usize,
    /// Newton iterations before the solve fails.
    pub max_iterations: u64,
    /// The Krylov solve's first relative residual.
    pub forcing: f64,
    /// The same where the problem is stiff (`NewtonProblem::stiff`: a deep quench, where loose
    /// solves stall Newton).
    pub stiff_forcing: f64,
    /// Once the last update was within √tol.
    pub verify_forcing: f64,
    /// Solve an update in the local regime only to this relative residual first (`None`: to the
    /// forcing at once).
    pub last_forcing: Option<f64>,
    /// Whether `converged` may estimate the error an update leaves from the contraction.
    pub trust_contraction: bool,
    /// Updates that move no unknown by more than this fraction of its distance to the edge are
    /// taken whole, without a line search.
    pub straight: f64,
    /// Whether a curved update lets the particles it moved far solve their own equations (the
    /// ternary problem's `settle_dilute`).
    pub settle: bool,
}

impl NewtonOptions {
    /// The H⁻¹ problem's CG: converges so fast near the solution that 0.1 verifies.
    pub fn for_cg(tol: f64, max_krylov: usize) -> NewtonOptions {
        NewtonOptions {
            tol,
            max_krylov,
            max_iterations: 60,
            forcing: 1e-2,
            stiff_forcing: 1e-4,
            verify_forcing: 0.1,
            last_forcing: None,
            trust_contraction: false,
            straight: 0.25,
            settle: false,
        }
    }

    /// The primal problems' GMRES: with 0.1 the verifying updates of a variable mobility hover at
    /// 1–2·10⁻⁸, so 1e-3.
    pub fn for_gmres(tol: f64, max_krylov: usize) -> NewtonOptions {
        NewtonOptions {
            stiff_forcing: 1e-2,
            verify_forcing: 1e-3,
            ..NewtonOptions::for_cg(tol, max_krylov)
        }
    }

    /// The ternary problem: GMRES with the contraction estimate, the loose last update and the
    /// dilute particles settled.
    pub fn for_ternary(tol: f64, max_krylov: usize) -> NewtonOptions {
        NewtonOptions {
            last_forcing: Some(0.1),
            trust_contraction: true,
            settle: true,
            ..NewtonOptions::for_gmres(tol, max_krylov)
        }
    }

    /// The forcing of iteration `k` (from 1) after an update of size `last_err`.
    fn forcing_at(&self, k: u64, last_err: f64, stiff: bool) -> f64 {
        if last_err * last_err <= self.tol {
            return self.verify_forcing;
        }
        let base = if stiff {
            self.stiff_forcing
        } else {
            self.forcing
        };
        (base * 0.1f64.powi(((k - 1) / FORCING_DECADE) as i32)).max(MIN_FORCING)
    }

    /// Whether an update of size `err` ends Newton: within `tol` itself, or (`trust_contraction`),
    /// after a whole update of size `last`, the error it leaves within `tol`. Inexact Newton with
    /// the Krylov solve stopped at a relative residual η converges linearly at about η an
    /// iteration, so the error after this update is about ρ err with ρ = err/last, and
    /// ρ err/(1 − ρ) bounds the rest of the series (later updates contract at least as fast: the
    /// forcing only tightens). Only from a `last` below `LOCAL`: before that Newton is not yet in
    /// its local regime, and the contraction out of it says nothing of the next. An update solved
    /// only to a relative residual `loose` may be off by `loose` err more.
    fn converged(&self, err: f64, last: Option<f64>, loose: f64) -> bool {
        if err <= self.tol {
            return true;
        }
        match last {
            Some(last) if self.trust_contraction && last < LOCAL && err < 0.5 * last => {
                let rho = err / last;
                rho * err / (1.0 - rho) + loose * err <= self.tol
            }
            _ => false,
        }
    }
}

/// Why a nonlinear solve failed. The texts are those of the run's `error.txt`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NewtonError {
    #[error("Newton did not converge in {iterations} iterations (solver.newton_tol = {tol:e})")]
    NotConverged { iterations: u64, tol: f64 },
    #[error("Newton produced a non-finite update")]
    NonFinite,
    /// An iterate outside the domain of the logarithms, named.
    #[error("Newton left {0} despite damping")]
    LeftDomain(&'static str),
    #[error(
        "the line search on the Newton residual failed (GMRES relative residual {relative:.2e})"
    )]
    LineSearch { relative: f64 },
    /// The Krylov solver or its preconditioner.
    #[error(transparent)]
    Linear(#[from] crate::linsolve::SolveError),
}

/// What one nonlinear solve cost (or several, added up).
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveCost {
    pub newton: u64,
    pub krylov: u64,
    /// Solves that ended at round-off stagnation instead of meeting `solver.newton_tol`.
    pub stalled: u64,
}

impl std::ops::Add for SolveCost {
    type Output = SolveCost;

    fn add(self, other: SolveCost) -> SolveCost {
        SolveCost {
            newton: self.newton + other.newton,
            krylov: self.krylov + other.krylov,
            stalled: self.stalled + other.stalled,
        }
    }
}

/// A Krylov solve's outcome.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Krylov {
    pub iterations: u64,
    /// The relative residual it stopped at.
    pub relative: f64,
}

/// An update's size in the convergence measure: `err` with changes within four ulps counted as
/// zero, `big` without that allowance (whether the whole step is safe: four ulps can be all the
/// room x has below 1).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Size {
    pub err: f64,
    pub big: f64,
}

impl Size {
    /// The size of a binary update `delta` at `x`.
    pub fn binary(x: &[f64], delta: &[f64]) -> Size {
        let (mut err, mut big): (f64, f64) = (0.0, 0.0);
        for (&x, &dx) in x.iter().zip(delta) {
            let sx = x * (1.0 - x);
            err = err.max((dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / sx);
            big = big.max(dx.abs() / sx);
        }
        Size { err, big }
    }
}

/// `x += delta`: an update taken whole.
pub(crate) fn add(x: &mut [f64], delta: &[f64]) {
    x.iter_mut().zip(delta).for_each(|(x, d)| *x += d);
}

/// The damped step a problem took.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Taken {
    /// Its length along the curve (1: whole).
    pub theta: f64,
    /// The largest change of an unknown.
    pub applied: f64,
    /// The convergence measure of the step taken (problems whose `TEST` is `Test::Taken`).
    pub err: f64,
    /// The residual's norm before and after it, for problems that have one.
    pub residual: Option<(f64, f64)>,
}

/// Which update the convergence test measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Test {
    /// The Newton update δ, before damping; a converged δ is taken whole where that is safe, and
    /// not at all where it is not.
    Proposed,
    /// The update taken after damping (the H⁻¹ problem, whose curve is its objective's).
    Taken,
}

/// One step's nonlinear equation, as the engine drives it. Every method works on the problem's
/// own iterate and work vectors, allocated once.
pub(crate) trait NewtonProblem {
    const TEST: Test;
    /// What the iterate must stay inside ("(0, 1)", "the simplex").
    const DOMAIN: &'static str;

    /// Linearise at the iterate: the Jacobian's data, the preconditioner, the right-hand side.
    fn linearise(&mut self) -> Result<(), NewtonError>;
    /// Whether the linearised system is stiff (`NewtonOptions::stiff_forcing`).
    fn stiff(&self) -> bool {
        false
    }
    /// δ from `J δ = −r` to a relative residual `forcing` in at most `max` iterations, on the
    /// mass constraint.
    fn solve(&mut self, forcing: f64, max: usize) -> Result<Krylov, NewtonError>;
    /// δ improved to `forcing` (after a loose `solve`), in at most `max` iterations.
    fn refine(&mut self, forcing: f64, max: usize) -> Result<Krylov, NewtonError> {
        self.solve(forcing, max)
    }
    fn size(&mut self) -> Size;
    /// x += δ.
    fn take_whole(&mut self);
    /// A damped step along the problem's curve; `None` when no step reduces the merit.
    fn damp(&mut self, size: Size) -> Result<Option<Taken>, NewtonError>;
    /// Whether the iterate is inside the domain.
    fn inside(&self) -> bool;
}

/// Solve the problem from its current iterate.
pub(crate) fn solve<P: NewtonProblem>(
    p: &mut P,
    o: &NewtonOptions,
) -> Result<SolveCost, NewtonError> {
    let mut cost = SolveCost::default();
    let mut stalls = 0;
    let mut last_err = f64::INFINITY;
    // The last update's size when it was taken whole (for the contraction).
    let mut last_whole = None;
    loop {
        if cost.newton >= o.max_iterations {
            return Err(NewtonError::NotConverged {
                iterations: o.max_iterations,
                tol: o.tol,
            });
        }
        cost.newton += 1;
        p.linearise()?;
        let forcing = o.forcing_at(cost.newton, last_err, p.stiff());
        let local = o
            .last_forcing
            .filter(|&f| last_whole.is_some_and(|l| l < LOCAL) && forcing < f);
        let first = p.solve(local.unwrap_or(forcing), o.max_krylov)?;
        cost.krylov += first.iterations;
        let mut size = p.size();
        let mut loose = if local.is_some() { first.relative } else { 0.0 };
        if local.is_some() && !o.converged(size.err, last_whole, loose) {
            let max = o
                .max_krylov
                .saturating_sub(first.iterations as usize)
                .max(1);
            cost.krylov += p.refine(forcing, max)?.iterations;
            loose = 0.0;
            size = p.size();
        }
        if P::TEST == Test::Proposed {
            if !size.err.is_finite() {
                return Err(NewtonError::NonFinite);
            }
            if o.converged(size.err, last_whole, loose) {
                if size.big <= o.straight {
                    p.take_whole();
                }
                break;
            }
        }
        let Some(taken) = p.damp(size)? else {
            // No step reduces the residual: at its round-off floor if the update asked for is
            // within √tol, else a failure.
            if size.err * size.err <= o.tol {
                cost.stalled = 1;
                break;
            }
            return Err(NewtonError::LineSearch {
                relative: first.relative,
            });
        };
        let err = match P::TEST {
            Test::Proposed => size.err,
            Test::Taken => taken.err,
        };
        if !err.is_finite() {
            return Err(NewtonError::NonFinite);
        }
        if !p.inside() {
            return Err(NewtonError::LeftDomain(P::DOMAIN));
        }
        last_err = err;
        last_whole = (taken.theta == 1.0).then_some(err);
        if P::TEST == Test::Taken && err <= o.tol {
            break;
        }
        // Stagnation at round-off: an update that changes no unknown by more than a few ulps
        // of 1 (only possible where 1 − x is at the level of 1e-8 and below); or whole steps
        // already within √tol that no longer reduce the residual (by 10 % in each of two
        // iterations): its floor, set by the particles next to 1 − 10⁻⁹, whose c carries 7
        // digits of 1 − c. Where the test measures the update proposed, a stagnating update
        // must have been taken whole and the count restarts after one that moved; where it
        // measures the update taken, any two that changed nothing end the solve.
        let whole = taken.theta == 1.0;
        let flat = taken
            .residual
            .is_some_and(|(before, after)| whole && after > 0.9 * before && err * err <= o.tol);
        let proposed = P::TEST == Test::Proposed;
        if (taken.applied <= 16.0 * f64::EPSILON && (whole || !proposed)) || flat {
            stalls += 1;
            if stalls >= 2 {
                cost.stalled = 1;
                break;
            }
        } else if proposed {
            stalls = 0;
        }
    }
    Ok(cost)
}

/// Backtracking from `theta` (halved up to `tries` times) until `accept(θ)`; the θ accepted.
pub(crate) fn backtrack(
    mut theta: f64,
    tries: u32,
    mut accept: impl FnMut(f64) -> bool,
) -> Option<f64> {
    for _ in 0..tries {
        if accept(theta) {
            return Some(theta);
        }
        theta *= 0.5;
    }
    None
}

/// The largest change of logit(c) = ln(c/(1−c)) (or of a log-ratio) per Newton iteration at one
/// particle: the curved updates' cap.
pub(crate) const LOGIT_STEP: f64 = 8.0;
/// Fraction of the distance to the domain's edge a straight damped step may go.
pub(crate) const TO_BOUNDARY: f64 = 0.99;
/// Rows of the primal problems whose Jacobian diagonal exceeds the preconditioner's by this
/// factor are Jacobi rows.
pub(crate) const JACOBI_FACTOR: f64 = 10.0;
/// GMRES's Krylov vectors before a restart.
pub(crate) const RESTART: usize = 40;

/// A preconditioner constant rounded to the ladder 2^(k/4), so that a direct solver's
/// factorisation cache is reused.
pub(crate) fn ladder(x: f64) -> f64 {
    2f64.powf((x.log2() * 4.0).round() / 4.0)
}

/// 1/(1 + e^(−z)), with z limited so that the result stays strictly inside (0, 1) in floating
/// point: c ≥ e^(−700) and 1 − c ≥ e^(−35) ≈ 6·10⁻¹⁶ (a few ulps of 1, the finest step there).
pub(crate) fn sigmoid(z: f64) -> f64 {
    let z = z.clamp(-700.0, 35.0);
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// Exact mass for a binary step: `out = x + s x (1 − x)` with s restoring Σ V c of `c0`, so the
/// updates' round-off goes where c has room and no particle is pushed to 0 or 1.
pub(crate) fn restore_mass(v: &[f64], c0: &[f64], x: &[f64], out: &mut [f64]) {
    let (mut missing, mut weight) = (0.0, 0.0);
    for i in 0..x.len() {
        missing += v[i] * (c0[i] - x[i]);
        weight += v[i] * x[i] * (1.0 - x[i]);
    }
    let shift = missing / weight;
    for i in 0..x.len() {
        out[i] = x[i] + shift * x[i] * (1.0 - x[i]);
    }
}

/// The variable-step BDF2 coefficients of a step of Δt after one of Δt_prev (`prev`, order 2),
/// or backward Euler's (`None`): with ω = Δt/Δt_prev, γ₀ = (1+2ω)/(1+ω),
/// `γ₀ x − (1+ω) xⁿ + ω²/(1+ω) xⁿ⁻¹ = Δt F(x)`, i.e. `x − b = (Δt/γ₀) F(x)` with
/// b = xⁿ + k (xⁿ − xⁿ⁻¹).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bdf {
    pub g0: f64,
    pub k: f64,
    /// ω: the weight of the linear extrapolation (1+ω) xⁿ − ω xⁿ⁻¹.
    pub omega: f64,
    /// Whether this is the second-order step (the Douglas–Dupont term is on).
    pub second: bool,
}

impl Bdf {
    pub fn new(dt: f64, prev: Option<f64>) -> Bdf {
        match prev {
            None => Bdf {
                g0: 1.0,
                k: 0.0,
                omega: 0.0,
                second: false,
            },
            Some(dt_prev) => {
                let r = dt / dt_prev;
                let g0 = (1.0 + 2.0 * r) / (1.0 + r);
                Bdf {
                    g0,
                    k: r * r / ((1.0 + r) * g0),
                    omega: r,
                    second: true,
                }
            }
        }
    }
}

/// b = cⁿ + k (cⁿ − cⁿ⁻¹) and Newton's start for a binary step: the extrapolation
/// x = cⁿ + r (cⁿ − cⁿ⁻¹) when it moves no c by more than half its distance to 0 or 1, else cⁿ.
/// Returns the extrapolation's weight used (0 for cⁿ).
pub(crate) fn binary_start(
    c: &[f64],
    pc: &[f64],
    k: f64,
    r: f64,
    b: &mut [f64],
    x: &mut [f64],
) -> f64 {
    let mut r = r;
    for i in 0..c.len() {
        let (ci, xi) = (c[i], c[i] + r * (c[i] - pc[i]));
        b[i] = ci + k * (ci - pc[i]);
        x[i] = xi;
        if !(xi >= 0.5 * ci && 1.0 - xi >= 0.5 * (1.0 - ci)) {
            r = 0.0;
        }
    }
    if r == 0.0 {
        x.copy_from_slice(c);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// r_i(x) = logit(x_i) − a_i, whose root is σ(a_i): a problem with a known solution, solved
    /// exactly per component (J = diag 1/(x(1−x))), damped to 0.99 of the way to 0 or 1.
    struct Logit {
        a: Vec<f64>,
        x: Vec<f64>,
        delta: Vec<f64>,
        xt: Vec<f64>,
        /// Whether the line search refuses every step (to reach the failure path).
        refuse: bool,
    }

    impl Logit {
        fn new(a: &[f64], x0: f64) -> Logit {
            let n = a.len();
            Logit {
                a: a.to_vec(),
                x: vec![x0; n],
                delta: vec![0.0; n],
                xt: vec![0.0; n],
                refuse: false,
            }
        }

        fn norm(&self, x: &[f64]) -> f64 {
            x.iter()
                .zip(&self.a)
                .map(|(&x, a)| ((x / (1.0 - x)).ln() - a).powi(2))
                .sum::<f64>()
                .sqrt()
        }
    }

    impl NewtonProblem for Logit {
        const TEST: Test = Test::Proposed;
        const DOMAIN: &'static str = "(0, 1)";

        fn linearise(&mut self) -> Result<(), NewtonError> {
            Ok(())
        }

        fn solve(&mut self, _forcing: f64, _max: usize) -> Result<Krylov, NewtonError> {
            for i in 0..self.x.len() {
                let x = self.x[i];
                let r = (x / (1.0 - x)).ln() - self.a[i];
                self.delta[i] = -r * x * (1.0 - x);
            }
            Ok(Krylov {
                iterations: 1,
                relative: 0.0,
            })
        }

        fn size(&mut self) -> Size {
            Size::binary(&self.x, &self.delta)
        }

        fn take_whole(&mut self) {
            add(&mut self.x, &self.delta);
        }

        fn damp(&mut self, _size: Size) -> Result<Option<Taken>, NewtonError> {
            let mut theta: f64 = 1.0;
            for (&x, &d) in self.x.iter().zip(&self.delta) {
                if d < 0.0 {
                    theta = theta.min(TO_BOUNDARY * x / -d);
                } else if d > 0.0 {
                    theta = theta.min(TO_BOUNDARY * (1.0 - x) / d);
                }
            }
            let before = self.norm(&self.x);
            let refuse = self.refuse;
            let accepted = backtrack(theta, 40, |theta| {
                for i in 0..self.x.len() {
                    self.xt[i] = self.x[i] + theta * self.delta[i];
                }
                !refuse && self.norm(&self.xt) <= (1.0 - 1e-4 * theta) * before
            });
            let Some(theta) = accepted else {
                return Ok(None);
            };
            let applied = self
                .x
                .iter()
                .zip(&self.xt)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            std::mem::swap(&mut self.x, &mut self.xt);
            Ok(Some(Taken {
                theta,
                applied,
                err: f64::NAN,
                residual: Some((before, self.norm(&self.x))),
            }))
        }

        fn inside(&self) -> bool {
            self.x.iter().all(|&x| x > 0.0 && x < 1.0)
        }
    }

    const A: [f64; 4] = [-12.0, -1.0, 0.5, 9.0];

    /// From far away (x = 0.5 for roots from 6e-6 to 1 − 1e-4) damped Newton reaches σ(a) to the
    /// tolerance in the convergence measure, and the iterations are those of Newton's quadratic
    /// convergence once close, not a crawl.
    #[test]
    fn reaches_a_known_root_from_far_away() {
        let mut p = Logit::new(&A, 0.5);
        let cost = solve(&mut p, &NewtonOptions::for_gmres(1e-10, 10)).unwrap();
        for (&x, &a) in p.x.iter().zip(&A) {
            let root = 1.0 / (1.0 + (-a).exp());
            assert!(
                (x - root).abs() <= 1e-9 * root * (1.0 - root),
                "x = {x}, root {root}"
            );
        }
        assert!(cost.newton <= 25, "{} iterations", cost.newton);
        assert_eq!(cost.stalled, 0);
    }

    /// A solve that needs more iterations than allowed fails with the error that names the
    /// tolerance, and one whose line search finds nothing fails as such.
    #[test]
    fn failures_are_typed_and_named() {
        let mut p = Logit::new(&A, 0.5);
        let o = NewtonOptions {
            max_iterations: 2,
            ..NewtonOptions::for_gmres(1e-10, 10)
        };
        let e = solve(&mut p, &o).unwrap_err();
        assert_eq!(
            e,
            NewtonError::NotConverged {
                iterations: 2,
                tol: 1e-10
            }
        );
        assert_eq!(
            e.to_string(),
            "Newton did not converge in 2 iterations (solver.newton_tol = 1e-10)"
        );
        let mut p = Logit::new(&A, 0.5);
        p.refuse = true;
        let e = solve(&mut p, &NewtonOptions::for_gmres(1e-10, 10)).unwrap_err();
        assert!(matches!(e, NewtonError::LineSearch { .. }), "{e}");
    }

    /// The contraction estimate ends Newton once the error an update leaves is within the
    /// tolerance, one iteration before the update itself is: the same root to the tolerance.
    #[test]
    fn the_contraction_estimate_saves_the_confirming_iteration() {
        let run = |trust: bool| {
            let mut p = Logit::new(&[-1.0, 0.5, 2.0], 0.3);
            let o = NewtonOptions {
                trust_contraction: trust,
                ..NewtonOptions::for_gmres(1e-6, 10)
            };
            let cost = solve(&mut p, &o).unwrap();
            (p.x, cost.newton)
        };
        let ((x_plain, k_plain), (x_trust, k_trust)) = (run(false), run(true));
        assert!(k_trust < k_plain, "{k_trust} against {k_plain}");
        for (a, b) in x_plain.iter().zip(&x_trust) {
            assert!((a - b).abs() <= 1e-6 * a * (1.0 - a), "{a} {b}");
        }
    }

    /// The forcing tightens tenfold every six iterations, verifies loosely once the last update
    /// was within √tol, and never goes below its floor.
    #[test]
    fn forcing_schedule() {
        let o = NewtonOptions::for_cg(1e-8, 10);
        assert_eq!(o.forcing_at(1, f64::INFINITY, false), 1e-2);
        assert_eq!(o.forcing_at(7, 1.0, false), 1e-2 * 0.1);
        assert_eq!(o.forcing_at(1, f64::INFINITY, true), 1e-4);
        assert_eq!(o.forcing_at(3, 1e-5, false), 0.1);
        assert_eq!(o.forcing_at(60, 1.0, true), MIN_FORCING);
    }
}
