//! Convex splitting for logarithmic free energies (Chen, Wang, Wang & Wise, J. Comput. Phys. X 3
//! (2019) 100031): f0 = f_vex + f_cave with the convex, singular part f_vex (the entropy) and the
//! κ term implicit, the concave part f_cave (ω c(1−c), χ c(1−c)) explicit.
//!
//! - order 1: `(c − cⁿ)/Δt = M L [f_vex'(c) + f_cave'(cⁿ) − κ L c]`;
//! - order 2: variable-step BDF2 with ω = Δtₙ/Δtₙ₋₁, γ₀ = (1+2ω)/(1+ω),
//!   `γ₀ c − (1+ω) cⁿ + ω²/(1+ω) cⁿ⁻¹ = Δt M L μ`,
//!   `μ = f_vex'(c) + f_cave'((1+ω) cⁿ − ω cⁿ⁻¹) − κ L c − A Δt M L (c − cⁿ)` with the
//!   Douglas–Dupont coefficient A = ℓ²/16, ℓ = max |f_cave''| (Yan, Chen, Wang & Wise 2018 prove
//!   energy stability for A ≥ 1/16 with ℓ = 1; the bound scales as ℓ²/M).
//!
//! Either step is `c − b = −τ K μ(c)` with K = −L, τ = Δt M/γ₀ and b of the mass of cⁿ: the
//! Euler–Lagrange equation of the strictly convex functional
//!
//! ```text
//! Φ(c) = ‖c − b‖²_{H⁻¹}/(2τ) + Σ V [f_vex(c) + g c] + (κ'/2) ⟨c, K c⟩
//! ```
//!
//! on the set of the same mass, with g the explicit part and κ' = κ + A Δt M. It is solved by
//! damped Newton: the Newton direction comes from PCG in the H⁻¹ form (`linsolve::pcg`), the step
//! is cut to 0.99 of the distance to 0 or 1 at every particle, and a line search on Φ' keeps Φ
//! decreasing. Converged: max |δc_i| / (c_i (1 − c_i)) ≤ `solver.newton_tol`, changes within four
//! ulps of c_i counting as zero (stagnation at round-off). A step that does not converge is
//! rejected, never accepted.
//!
//! The H⁻¹ term needs K⁺(c − b). Newton starts from cⁿ, so it needs K⁺(cⁿ − b) = −k K⁺(cⁿ − cⁿ⁻¹)
//! (k = ω²/((1+ω)γ₀)); that increment's K⁺ image is the converged K⁺(c − cⁿ) the previous step
//! carried along (CG carries K⁺ of its iterates), kept in the state as `d`.
//!
//! A degenerate mobility (`model.mobility = { kind = "degenerate" }`) replaces M L by the pair
//! operator L_M and is solved by Newton–GMRES in the primal form: `convex_splitting_mobility`,
//! with its own account of what carries over. The constant-mobility path here is unchanged.
//!
//! Adaptive steps use step doubling (one step of Δt against two of Δt/2, three solves), chosen by
//! measurement: on 50 × 50 to t = 1500 at the default tolerance, doubling took 3 757 steps and
//! 44 s; the embedded estimate (BDF1 against BDF2 from the same state, two solves a step, error
//! ∝ Δt²) took 55 368 steps and 186 s, because it measures the first-order solution's error. It
//! also sees the Douglas–Dupont term's and the splitting's errors, which scale with Δt.

// Index loops over several equally long vectors read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use super::controller::StepClock;
use super::convex_splitting_mobility::{MobilityNewton, StepParams, StepStart};
use super::{check_field, StepReport, StepperState, TimeStepper};
use crate::config::StepControl;
use crate::error::Result;
use crate::linsolve::pcg::{project, HmOneCg, HmOneSystem};
use crate::linsolve::LinearSolver;
use crate::scene::Scene;
use std::f64::consts::PI;

/// Fraction of the distance to 0 and 1 a damped Newton step may go.
const TO_BOUNDARY: f64 = 0.99;
/// Relative (preconditioned) residual at which CG stops; Newton then converges linearly at this
/// rate on top of its quadratic rate. Measured on the validation scene to t = 120 (935 steps):
/// 1e-1 18.7 s, 1e-2 17.8 s, 3e-3 19.0 s, 1e-4 21.9 s, 1e-6 29.3 s (shared 2-core machine).
const CG_FORCING: f64 = 1e-2;
const CG_FORCING_SPREAD: f64 = 1e-4;
/// Once the last update was so small that the next one should already meet `newton_tol`
/// (quadratic convergence), its Krylov solve only has to measure it: a loose one suffices.
const VERIFY_FORCING: f64 = 0.1;
const MAX_NEWTON: u32 = 60;
/// Largest |δc_i| / (c_i(1−c_i)) for which the full Newton step is taken without a line search.
const STRAIGHT: f64 = 0.25;
/// f_vex'' max/min ratio at cⁿ above which the preconditioner has Jacobi rows (FFT path).
const JACOBI_SPREAD: f64 = 1e3;
/// Jacobi rows: f_vex'' above this fraction of 1/(τ λ_min) (and above κ λ_max). Measured on
/// kBT = 0.05 from t = 22, just after separation (f_vex'' up to 5·10⁷, 100 × 100, adaptive
/// order 2), 40 s of run: 0.01 and 0.03 reach t = 30 (71 000 and 73 000 CG iterations), 0.1
/// t = 28, 0.3 t = 25; with diagonal scaling instead of Jacobi rows, t = 22.8 after 120 s (CG
/// 300–2000 per Newton iteration, against 25–45 now).
const JACOBI_FRACTION: f64 = 0.03;
/// The largest change of logit(c) = ln(c/(1−c)) per Newton iteration at one particle (FFT path).
const LOGIT_STEP: f64 = 8.0;
/// Preconditioner constants d̄ are rounded to this ladder (2^(k/4)) so that a direct solver's
/// factorisation cache is reused.
const DBAR_LADDER: f64 = 4.0;

/// A state a step starts from, and what the step needs of its history.
struct History<'h> {
    c: &'h [f64],
    /// c one level back (order 2), and the step from it to `c`.
    prev: Option<(&'h [f64], f64)>,
    /// K⁺(c − prev), when `prev` is set.
    d: &'h [f64],
    /// A better start for Newton than extrapolating the history (inside (0, 1), of c's mass).
    guess: Option<&'h [f64]>,
}

/// Newton work vectors, allocated once.
struct Work {
    x: Vec<f64>,
    e: Vec<f64>,
    g: Vec<f64>,
    lx: Vec<f64>,
    mu: Vec<f64>,
    rhs: Vec<f64>,
    dvex: Vec<f64>,
    delta: Vec<f64>,
    delta_t: Vec<f64>,
    ldelta: Vec<f64>,
    jacobi: Vec<f64>,
    b: Vec<f64>,
    s: Vec<f64>,
    ds: Vec<f64>,
    ctrial: Vec<f64>,
    y: Vec<f64>,
    yt: Vec<f64>,
    et: Vec<f64>,
    lc: Vec<f64>,
    cg: HmOneCg,
}

impl Work {
    fn new(n: usize) -> Work {
        let z = || vec![0.0; n];
        Work {
            x: z(),
            e: z(),
            g: z(),
            lx: z(),
            mu: z(),
            rhs: z(),
            dvex: z(),
            delta: z(),
            delta_t: z(),
            ldelta: z(),
            jacobi: z(),
            b: z(),
            s: z(),
            ds: z(),
            ctrial: z(),
            y: z(),
            yt: z(),
            et: z(),
            lc: z(),
            cg: HmOneCg::new(n),
        }
    }
}

/// What one nonlinear solve cost (or several, added up).
#[derive(Clone, Copy, Debug, Default)]
pub struct SolveCost {
    pub newton: u64,
    pub krylov: u64,
    /// Solves that ended at round-off stagnation (the update or the residual no longer falling,
    /// with the update within √newton_tol) instead of meeting `solver.newton_tol`.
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

pub struct ConvexSplitting<'a> {
    scene: &'a Scene,
    solver: Box<dyn LinearSolver + 'a>,
    order: u8,
    newton_tol: f64,
    max_cg: usize,
    /// Douglas–Dupont A (order 2).
    dd: f64,
    total_volume: f64,
    /// Whether the solver applies K⁺ exactly, so that the curved update and Jacobi rows can be used.
    has_pinv: bool,
    clock: StepClock,
    /// The state before the current one, with K⁺(now − prev).
    prev_c: Vec<f64>,
    d: Vec<f64>,
    // Results of an attempt: full step (c, d), half step, two half steps.
    full: (Vec<f64>, Vec<f64>),
    half: (Vec<f64>, Vec<f64>),
    double: (Vec<f64>, Vec<f64>),
    /// Newton's start for the first half step.
    guess: Vec<f64>,
    work: Work,
    /// The Newton–GMRES solver of a variable mobility (`None`: constant M, the H⁻¹ form above).
    variable: Option<MobilityNewton<'a>>,
}

impl<'a> ConvexSplitting<'a> {
    pub fn new(scene: &'a Scene, t: &StepControl) -> Result<Self> {
        let fe = &*scene.free_energy;
        if !fe.has_convex_split() {
            return Err(crate::bad_input!(
                "key `time.scheme` = \"convex_splitting\" needs a logarithmic free energy (regular_solution or flory_huggins)"
            ));
        }
        let mut solver = crate::linsolve::for_scene(scene, &scene.config.solver)?;
        let n = scene.len();
        let has_pinv = solver.pseudo_inverse(&vec![0.0; n], &mut vec![0.0; n]);
        let l = fe.cave_curvature();
        let z = || vec![0.0; n];
        Ok(ConvexSplitting {
            scene,
            solver,
            order: t.order,
            newton_tol: scene.config.solver.newton_tol,
            max_cg: scene.config.solver.max_iterations,
            dd: l * l / 16.0,
            total_volume: scene.volume.iter().sum(),
            has_pinv,
            clock: StepClock::new(t, 1),
            prev_c: z(),
            d: z(),
            full: (z(), z()),
            half: (z(), z()),
            double: (z(), z()),
            guess: z(),
            work: Work::new(n),
            variable: MobilityNewton::new(scene),
        })
    }

    /// One step of length `dt` from `h` into `(out_c, out_d)`: BDF2 when order 2 and a previous
    /// level exist, backward Euler otherwise.
    #[allow(clippy::too_many_arguments)]
    fn solve_step(
        scene: &Scene,
        solver: &mut dyn LinearSolver,
        w: &mut Work,
        (order, newton_tol, max_cg, dd, total_volume, has_pinv): (u8, f64, usize, f64, f64, bool),
        h: &History,
        dt: f64,
        out: (&mut [f64], &mut [f64]),
    ) -> std::result::Result<SolveCost, String> {
        let fe = &*scene.free_energy;
        let m = scene.mobility;
        let v = &scene.volume[..];
        let n = h.c.len();
        let lap = &scene.laplacian;
        // τ, k (b − cⁿ = k (cⁿ − cⁿ⁻¹)), the extrapolation weight of the concave part, κ'.
        let (tau, k, wex, kappa) = match h.prev.filter(|_| order == 2) {
            None => (dt * m, 0.0, 0.0, scene.kappa),
            Some((_, dt_prev)) => {
                let r = dt / dt_prev;
                let g0 = (1.0 + 2.0 * r) / (1.0 + r);
                (
                    dt * m / g0,
                    r * r / ((1.0 + r) * g0),
                    r,
                    scene.kappa + dd * dt * m,
                )
            }
        };
        let dd_t = kappa - scene.kappa;
        // g = f_cave'(extrapolated c) + A Δt M L cⁿ (the Douglas–Dupont term's explicit half).
        lap.apply_serial(h.c, &mut w.lx);
        let pc = h.prev.map(|p| p.0).unwrap_or(h.c);
        for i in 0..n {
            let ce = h.c[i] + wex * (h.c[i] - pc[i]);
            w.g[i] = fe.cave_df(ce) + dd_t * w.lx[i];
        }
        // Newton starts from the linear extrapolation x = cⁿ + r (cⁿ − cⁿ⁻¹), r = Δt/Δtₙ₋₁, when
        // it moves no c by more than half its distance to 0 or 1, else from cⁿ. Then
        // e = K⁺(x − b) = (r − k) d with b = cⁿ + k (cⁿ − cⁿ⁻¹) and d = K⁺(cⁿ − cⁿ⁻¹).
        let mut r = h.prev.map_or(0.0, |(_, dt_prev)| dt / dt_prev);
        for i in 0..n {
            let (c, x) = (h.c[i], h.c[i] + r * (h.c[i] - pc[i]));
            w.b[i] = c + k * (c - pc[i]);
            w.x[i] = x;
            if !(x >= 0.5 * c && 1.0 - x >= 0.5 * (1.0 - c)) {
                r = 0.0;
            }
        }
        if r == 0.0 {
            w.x.copy_from_slice(h.c);
        }
        for i in 0..n {
            w.e[i] = (r - k) * h.d[i];
        }
        if let (Some(guess), true) = (h.guess, has_pinv) {
            w.x.copy_from_slice(guess);
            for i in 0..n {
                w.y[i] = w.x[i] - w.b[i];
            }
            project(v, total_volume, &mut w.y);
            solver.pseudo_inverse(&w.y, &mut w.e);
        }
        // The preconditioner's constant d̄ from f_vex'' at cⁿ; with the FFT, again whenever a
        // Newton iterate first spans decades of f_vex'' (a step into a deep quench's separation).
        for i in 0..n {
            w.dvex[i] = fe.vex_d2f(h.c[i]);
        }
        let (mut spread, dbar) = preconditioner_constant(&w.dvex, v, total_volume, kappa, has_pinv);
        solver.prepare(tau * dbar, tau * kappa)?;
        // Jacobi rows where f_vex'' dominates A's off-diagonal part K⁺/τ + κK: above all of
        // κK's largest symbol, and above a fraction of K⁺/τ's (a vector on a bulk patch meets
        // far less of K⁺ than its longest mode).
        let nu = {
            let l = &scene.lattice;
            let len = (0..l.dim()).map(|a| l.box_length(a)).fold(0.0, f64::max);
            let lam1 = scene.stencil.symbol([2.0 * PI / len, 0.0, 0.0]).abs();
            let kz = if l.dim() == 3 { PI / l.spacing } else { 0.0 };
            let lmax = scene
                .stencil
                .symbol([PI / l.spacing, PI / l.spacing, kz])
                .abs();
            (JACOBI_FRACTION / (tau * lam1)).max(kappa * lmax)
        };
        let mut cost = SolveCost::default();
        let mut stalls = 0;
        let mut last_err = f64::INFINITY;
        loop {
            if cost.newton >= MAX_NEWTON as u64 {
                return Err(format!(
                    "Newton did not converge in {MAX_NEWTON} iterations (solver.newton_tol = {newton_tol:e})"
                ));
            }
            cost.newton += 1;
            // μ(x) and the gradient of Φ: rhs = −(e/τ + P μ).
            lap.apply_serial(&w.x, &mut w.lx);
            for i in 0..n {
                let x = w.x[i];
                w.mu[i] = fe.vex_df(x) + w.g[i] - kappa * w.lx[i];
                w.rhs[i] = -(w.e[i] / tau + w.mu[i]);
                w.dvex[i] = fe.vex_d2f(x);
                w.jacobi[i] = if w.dvex[i] > nu {
                    1.0 / (w.dvex[i] + nu)
                } else {
                    0.0
                };
            }
            if has_pinv && !spread {
                let (now, dbar) = preconditioner_constant(&w.dvex, v, total_volume, kappa, true);
                if now {
                    spread = true;
                    solver.prepare(tau * dbar, tau * kappa)?;
                }
            }
            project(v, total_volume, &mut w.rhs);
            let sys = HmOneSystem {
                laplacian: lap,
                volume: v,
                total_volume,
                d: &w.dvex,
                tau,
                kappa,
            };
            // Where f_vex'' spans decades (deep quenches) loose Krylov solves stall Newton
            // (kBT = 0.05, Δt = 2: 1e-2 fails to converge, 1e-4 converges); and tighter ones
            // whenever Newton is slow: ÷10 every 6 iterations.
            let base = if spread {
                CG_FORCING_SPREAD
            } else {
                CG_FORCING
            };
            let forcing = if last_err * last_err <= newton_tol {
                VERIFY_FORCING
            } else {
                (base * 0.1f64.powi(((cost.newton - 1) / 6) as i32)).max(1e-10)
            };
            let cg = if has_pinv {
                w.cg.solve_split(
                    &sys,
                    solver,
                    spread.then_some(&w.jacobi[..]),
                    &w.rhs,
                    forcing,
                    max_cg,
                    &mut w.delta,
                    &mut w.delta_t,
                )?
            } else {
                w.cg.solve(
                    &sys,
                    solver,
                    &w.rhs,
                    forcing,
                    max_cg,
                    &mut w.delta,
                    &mut w.delta_t,
                )?
            };
            cost.krylov += cg.iterations;
            project(v, total_volume, &mut w.delta);
            let mut big: f64 = 0.0;
            for i in 0..n {
                big = big.max(w.delta[i].abs() / (w.x[i] * (1.0 - w.x[i])));
            }
            let (_theta, err, change, _slope0) = if has_pinv && big > STRAIGHT {
                Self::curved_update(scene, solver, w, (tau, kappa, total_volume))?
            } else if has_pinv {
                // A small step (no c moves by more than STRAIGHT of its distance to 0 or 1):
                // the plain Newton step, where Newton converges fast.
                let (mut err, mut change): (f64, f64) = (0.0, 0.0);
                for i in 0..n {
                    let (x, dx) = (w.x[i], w.delta[i]);
                    err = err.max((dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / (x * (1.0 - x)));
                    change = change.max(dx.abs());
                    w.x[i] = x + dx;
                    w.e[i] += w.delta_t[i];
                }
                (1.0, err, change, f64::NAN)
            } else {
                // Fraction to the boundary.
                let mut theta: f64 = 1.0;
                for i in 0..n {
                    let (x, dx) = (w.x[i], w.delta[i]);
                    if dx < 0.0 {
                        theta = theta.min(TO_BOUNDARY * x / -dx);
                    } else if dx > 0.0 {
                        theta = theta.min(TO_BOUNDARY * (1.0 - x) / dx);
                    }
                }
                // Line search on Φ'(θ) = ⟨(e + θ δ̃)/τ + μ(x + θ δ), δ⟩ (convex in θ, Φ'(0) < 0).
                let slope0 = -vdot(v, &w.rhs, &w.delta);
                if slope0 < 0.0 {
                    lap.apply_serial(&w.delta, &mut w.ldelta);
                    let slope = |th: f64, w: &Work| {
                        let mut s = 0.0;
                        for i in 0..n {
                            let x = w.x[i] + th * w.delta[i];
                            let mu = fe.vex_df(x) + w.g[i] - kappa * (w.lx[i] + th * w.ldelta[i]);
                            s += v[i] * ((w.e[i] + th * w.delta_t[i]) / tau + mu) * w.delta[i];
                        }
                        s
                    };
                    // Accept a slight overshoot of the minimum near convergence (round-off).
                    if slope(theta, w) > 1e-3 * -slope0 {
                        let (mut lo, mut hi) = (0.0, theta);
                        for _ in 0..40 {
                            let mid = 0.5 * (lo + hi);
                            if slope(mid, w) > 0.0 {
                                hi = mid;
                            } else {
                                lo = mid;
                            }
                        }
                        theta = if lo > 0.0 { lo } else { 0.5 * hi };
                    }
                }
                // Update, and measure the change relative to the distance from 0 and 1.
                let mut err: f64 = 0.0;
                let mut change: f64 = 0.0;
                for i in 0..n {
                    let x = w.x[i];
                    let dx = theta * w.delta[i];
                    let rel = (dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / (x * (1.0 - x));
                    err = err.max(rel);
                    change = change.max(dx.abs());
                    w.x[i] = x + dx;
                    w.e[i] += theta * w.delta_t[i];
                }
                (theta, err, change, slope0)
            };
            if !err.is_finite() {
                return Err("Newton produced a non-finite update".into());
            }
            if w.x.iter().any(|&x| !(x > 0.0 && x < 1.0)) {
                return Err("Newton left (0, 1) despite damping".into());
            }
            last_err = err;
            if err <= newton_tol {
                break;
            }
            // Stagnation at round-off: the update no longer changes any c by more than a few ulps
            // of 1 (only possible where 1 − c is at the level of 1e-8 and below).
            if change <= 16.0 * f64::EPSILON {
                stalls += 1;
                if stalls >= 2 {
                    cost.stalled = 1;
                    break;
                }
            }
        }
        // Exact mass: remove the round-off of the updates, in proportion to c(1 − c) so that no
        // particle is pushed to 0 or 1.
        let (mut missing, mut weight) = (0.0, 0.0);
        for i in 0..n {
            missing += v[i] * (h.c[i] - w.x[i]);
            weight += v[i] * w.x[i] * (1.0 - w.x[i]);
        }
        let shift = missing / weight;
        let (oc, od) = out;
        for i in 0..n {
            oc[i] = w.x[i] + shift * w.x[i] * (1.0 - w.x[i]);
            od[i] = w.e[i] + k * h.d[i];
        }
        Ok(cost)
    }

    /// The damped update where K⁺ is available (FFT): along the curve
    /// `c_i(θ) = σ(s_i + θ Δs_i + λ(θ))` in logit space s = ln(c/(1−c)), whose tangent at θ = 0 is
    /// the Newton direction δ (Δs_i = δ_i / (c_i(1−c_i))), with λ(θ) restoring the mass exactly.
    /// Every c stays in (0, 1) without a global fraction-to-boundary cut, so a particle whose
    /// Newton model wants c far below zero (the log term's linearisation at c ≈ 10⁻⁹ is poor)
    /// moves by at most a factor e^`LOGIT_STEP` per iteration while the others take the full
    /// step. Armijo backtracking on Φ keeps the convex objective decreasing. Returns
    /// (θ, relative change, largest change, Φ'(0)) and moves `w.x`, `w.e`.
    fn curved_update(
        scene: &Scene,
        solver: &mut dyn LinearSolver,
        w: &mut Work,
        (tau, kappa, total_volume): (f64, f64, f64),
    ) -> std::result::Result<(f64, f64, f64, f64), String> {
        let fe = &*scene.free_energy;
        let v = &scene.volume[..];
        let n = w.x.len();
        let lap = &scene.laplacian;
        for i in 0..n {
            let x = w.x[i];
            w.s[i] = x.ln() - (1.0 - x).ln();
            w.ds[i] = (w.delta[i] / (x * (1.0 - x))).clamp(-LOGIT_STEP, LOGIT_STEP);
        }
        // The curve's tangent, mass restored: S (Δs + λ'), λ' = −⟨S, Δs⟩/⟨S, 1⟩.
        let (mut a, mut bsum) = (0.0, 0.0);
        for i in 0..n {
            let sx = w.x[i] * (1.0 - w.x[i]);
            a += v[i] * sx * w.ds[i];
            bsum += v[i] * sx;
        }
        let lam1 = -a / bsum;
        let mut slope0 = 0.0;
        for i in 0..n {
            slope0 -= v[i] * w.rhs[i] * w.x[i] * (1.0 - w.x[i]) * (w.ds[i] + lam1);
        }
        if slope0.is_nan() || slope0 >= 0.0 {
            // Clamping spoilt descent: follow δ itself, shortened so that no |θ Δs| exceeds the cap.
            let mut big: f64 = 0.0;
            for i in 0..n {
                w.ds[i] = w.delta[i] / (w.x[i] * (1.0 - w.x[i]));
                big = big.max(w.ds[i].abs());
            }
            let scale = (LOGIT_STEP / big).min(1.0);
            w.ds.iter_mut().for_each(|d| *d *= scale);
            slope0 = vdot(v, &w.rhs, &w.delta) * -scale;
        }
        // Φ(x), up to the constant ⟨b, ·⟩ terms that cancel in differences:
        // ⟨x − b, e⟩/(2τ) + Σ V [f_vex(x) + g x] − (κ'/2) ⟨x, L x⟩, with L x in w.lx.
        let phi = |c: &[f64], e: &[f64], lc: &[f64], w: &Work| {
            let mut p = 0.0;
            for i in 0..n {
                p += v[i]
                    * ((c[i] - w.b[i]) * e[i] / (2.0 * tau) + fe.vex_f(c[i]) + w.g[i] * c[i]
                        - 0.5 * kappa * c[i] * lc[i]);
            }
            p
        };
        let phi0 = phi(&w.x, &w.e, &w.lx, w);
        let mut m0 = 0.0;
        for i in 0..n {
            m0 += v[i] * w.x[i];
        }
        let mut theta = 1.0;
        for _ in 0..40 {
            // c(θ) with λ from Newton on the mass (monotone in λ).
            let mut lam = theta * lam1;
            for _ in 0..50 {
                let (mut m, mut dm) = (0.0, 0.0);
                for i in 0..n {
                    let c = sigmoid(w.s[i] + theta * w.ds[i] + lam);
                    w.ctrial[i] = c;
                    m += v[i] * c;
                    dm += v[i] * c * (1.0 - c);
                }
                let step = (m0 - m) / dm;
                lam += step;
                if step.abs() <= 1e-15 * (1.0 + lam.abs()) {
                    break;
                }
            }
            for i in 0..n {
                w.ctrial[i] = sigmoid(w.s[i] + theta * w.ds[i] + lam);
                w.y[i] = w.ctrial[i] - w.x[i];
            }
            project(v, total_volume, &mut w.y);
            solver.pseudo_inverse(&w.y, &mut w.yt);
            for i in 0..n {
                w.et[i] = w.e[i] + w.yt[i];
            }
            lap.apply_serial(&w.ctrial, &mut w.lc);
            let phi1 = phi(&w.ctrial, &w.et, &w.lc, w);
            let negligible = -slope0 * theta <= 1e-13 * phi0.abs().max(1.0);
            if phi1 <= phi0 + 1e-4 * theta * slope0 || negligible {
                break;
            }
            theta *= 0.5;
        }
        let (mut err, mut change): (f64, f64) = (0.0, 0.0);
        for i in 0..n {
            let x = w.x[i];
            let dx = w.ctrial[i] - x;
            err = err.max((dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / (x * (1.0 - x)));
            change = change.max(dx.abs());
            w.x[i] = w.ctrial[i];
            w.e[i] += w.yt[i];
        }
        Ok((theta, err, change, slope0))
    }

    fn params(&self) -> (u8, f64, usize, f64, f64, bool) {
        (
            self.order,
            self.newton_tol,
            self.max_cg,
            self.dd,
            self.total_volume,
            self.has_pinv,
        )
    }

    /// The step's result: into `self.double` (adaptive: two half steps, with `self.full` the
    /// single step) or `self.full` (fixed step).
    fn attempt(&mut self, c: &[f64], dt: f64) -> std::result::Result<SolveCost, String> {
        if self.variable.is_some() {
            return self.attempt_variable(c, dt);
        }
        let p = self.params();
        let scene = self.scene;
        let solver = &mut *self.solver;
        let now = History {
            c,
            prev: self.clock.now_dt.map(|d| (&self.prev_c[..], d)),
            d: &self.d,
            guess: None,
        };
        let mut cost = Self::solve_step(
            scene,
            solver,
            &mut self.work,
            p,
            &now,
            dt,
            (&mut self.full.0, &mut self.full.1),
        )?;
        if self.clock.adaptive() {
            // The half steps start from what the full step found: halfway there, and there.
            for i in 0..c.len() {
                self.guess[i] = 0.5 * (c[i] + self.full.0[i]);
            }
            let first = History {
                guess: Some(&self.guess),
                ..now
            };
            let c1 = Self::solve_step(
                scene,
                solver,
                &mut self.work,
                p,
                &first,
                0.5 * dt,
                (&mut self.half.0, &mut self.half.1),
            )?;
            let mid = History {
                c: &self.half.0,
                prev: Some((c, 0.5 * dt)),
                d: &self.half.1,
                guess: Some(&self.full.0),
            };
            let c2 = Self::solve_step(
                scene,
                solver,
                &mut self.work,
                p,
                &mid,
                0.5 * dt,
                (&mut self.double.0, &mut self.double.1),
            )?;
            cost = cost + c1 + c2;
        }
        Ok(cost)
    }

    /// `attempt` under a variable mobility: the same steps, solved by `MobilityNewton`. The H⁻¹
    /// images `d` are not used there and stay zero.
    fn attempt_variable(&mut self, c: &[f64], dt: f64) -> std::result::Result<SolveCost, String> {
        let p = StepParams {
            order: self.order,
            newton_tol: self.newton_tol,
            max_krylov: self.max_cg,
            dd: self.dd,
            total_volume: self.total_volume,
        };
        let scene = self.scene;
        let solver = &mut *self.solver;
        let mn = self.variable.as_mut().expect("a variable mobility");
        let prev = self.clock.now_dt.map(|d| (&self.prev_c[..], d));
        let start = StepStart {
            c,
            prev,
            guess: None,
        };
        let mut cost = mn.solve_step(scene, solver, &p, start, dt, &mut self.full.0)?;
        if self.clock.adaptive() {
            for i in 0..c.len() {
                self.guess[i] = 0.5 * (c[i] + self.full.0[i]);
            }
            let c1 = mn.solve_step(
                scene,
                solver,
                &p,
                StepStart {
                    c,
                    prev,
                    guess: Some(&self.guess),
                },
                0.5 * dt,
                &mut self.half.0,
            )?;
            let c2 = mn.solve_step(
                scene,
                solver,
                &p,
                StepStart {
                    c: &self.half.0,
                    prev: Some((c, 0.5 * dt)),
                    guess: Some(&self.full.0),
                },
                0.5 * dt,
                &mut self.double.0,
            )?;
            cost = cost + c1 + c2;
        }
        Ok(cost)
    }
}

/// Whether f_vex'' (`d`) spans decades, so that the preconditioner takes Jacobi rows (only
/// where the solver has K⁺), and its constant d̄ on a ladder: the V-weighted mean of f_vex'', or
/// with Jacobi rows the geometric mean of the smallest f_vex'' and that plus the operator's
/// κ'|λ|max (≈ 4κ'), for the interfaces.
fn preconditioner_constant(
    d: &[f64],
    v: &[f64],
    total_volume: f64,
    kappa: f64,
    has_pinv: bool,
) -> (bool, f64) {
    let (mut dm, mut dmin, mut dmax) = (0.0, f64::INFINITY, 0.0f64);
    for i in 0..d.len() {
        dm += v[i] * d[i];
        dmin = dmin.min(d[i]);
        dmax = dmax.max(d[i]);
    }
    let spread = has_pinv && dmax > JACOBI_SPREAD * dmin;
    let dbar = if spread {
        (dmin * (dmin + 4.0 * kappa)).sqrt()
    } else {
        dm / total_volume
    };
    (
        spread,
        2f64.powf((dbar.log2() * DBAR_LADDER).round() / DBAR_LADDER),
    )
}

/// 1/(1 + e^(−z)), with z limited so that the result stays strictly inside (0, 1) in floating
/// point: c ≥ e^(−700) and 1 − c ≥ e^(−35) ≈ 6·10⁻¹⁶ (a few ulps of 1, the finest step there).
fn sigmoid(z: f64) -> f64 {
    let z = z.clamp(-700.0, 35.0);
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

fn vdot(v: &[f64], a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for i in 0..a.len() {
        s += v[i] * a[i] * b[i];
    }
    s
}

impl TimeStepper for ConvexSplitting<'_> {
    fn time(&self) -> f64 {
        self.clock.t
    }

    fn steps(&self) -> u64 {
        self.clock.steps
    }

    fn step(&mut self, c: &mut [f64], t_stop: f64) -> Result<StepReport> {
        let mut report = StepReport::default();
        let adaptive = self.clock.adaptive();
        loop {
            let dt = self.clock.propose(t_stop, report.rejected)?;
            let attempt = self.attempt(c, dt);
            let result = if adaptive {
                &self.double.0
            } else {
                &self.full.0
            };
            let (step, t) = (self.clock.steps + 1, self.clock.t + dt);
            let outcome = attempt.and_then(|cost| {
                check_field(result, true, step, t)
                    .map(|_| cost)
                    .map_err(|e| e.to_string())
            });
            let Some(cost) = self.clock.settle(outcome, dt)? else {
                report.rejected += 1;
                continue;
            };
            report.newton_iterations += cost.newton;
            report.solver_iterations += cost.krylov;
            report.stalled_solves += cost.stalled;
            if !self.clock.accept((&self.full.0, &self.double.0), dt) {
                report.rejected += 1;
                continue;
            }
            // Accept: shift the history. Adaptive steps end on the second half step.
            if adaptive {
                std::mem::swap(&mut self.prev_c, &mut self.half.0);
                std::mem::swap(&mut self.d, &mut self.double.1);
                c.copy_from_slice(&self.double.0);
            } else {
                self.prev_c.copy_from_slice(c);
                std::mem::swap(&mut self.d, &mut self.full.1);
                c.copy_from_slice(&self.full.0);
            }
            self.clock.advance(dt, t_stop);
            report.dt = dt;
            return Ok(report);
        }
    }

    fn save_state(&self) -> StepperState {
        StepperState::ConvexSplitting(self.clock.save(self.prev_c.clone(), self.d.clone()))
    }

    fn restore_state(&mut self, state: &StepperState, c: &[f64]) -> Result<()> {
        let s = match state {
            StepperState::ConvexSplitting(s) => s,
            _ => {
                return Err(crate::bad_input!(
                    "the checkpoint is of another scheme, but time.scheme = \"convex_splitting\""
                ))
            }
        };
        let n = self.scene.len();
        if s.prev_c.len() != n || s.d.len() != n || c.len() != n {
            return Err(crate::bad_input!(
                "the checkpoint holds {} particles, the scene {n}",
                s.prev_c.len()
            ));
        }
        self.clock.restore(s)?;
        self.prev_c.copy_from_slice(&s.prev_c);
        self.d.copy_from_slice(&s.d);
        Ok(())
    }

    fn describe(&self) -> String {
        let mode = self.clock.describe();
        match &self.variable {
            None => format!(
                "convex splitting order {} ({mode}), Newton tol = {:e}, PCG with the {} solver",
                self.order,
                self.newton_tol,
                self.solver.name()
            ),
            Some(_) => format!(
                "convex splitting order {} ({mode}), variable mobility (M at {}), Newton tol = {:e}, GMRES with the {} solver as preconditioner",
                self.order,
                if self.order == 2 { "the extrapolated c" } else { "c^n" },
                self.newton_tol,
                self.solver.name()
            ),
        }
    }
}
