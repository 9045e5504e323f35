//! The convex-splitting step under a variable mobility (`model.mobility = { kind = "degenerate" }`,
//! M(c) = m0 c(1−c)): the Newton–GMRES solve of one step of `super::convex_splitting`.
//!
//! **The scheme.** `M L` of the constant case becomes `L_M`, the operator of the seed's Eq. 17
//! with the pair mobility ½(M_i + M_j) (`operators::MobilityLaplacian`), frozen over the step:
//!
//! - order 1: `(c − cⁿ)/Δt = L_M μ(c)`, M at cⁿ;
//! - order 2: the variable-step BDF2 with the Douglas–Dupont term of `super::convex_splitting`,
//!   `M L → L_M`, M at the extrapolation (1+ω)cⁿ − ωcⁿ⁻¹ kept within half of cⁿ's distance to 0
//!   and 1 (so M > 0 at every particle), and the Douglas–Dupont coefficient A Δt M_ref with the
//!   largest M, M_ref = m0/4.
//!
//! With K_M = −L_M and K = −L one step is `c − b = −τ K_M μ(c)`, τ = Δt/γ₀ (Δt at order 1),
//! b of the mass of cⁿ, μ = f_vex'(c) + g − κ' L c as in the constant case.
//!
//! *Why M extrapolated at order 2.* 32 × 32, m0 = 4, initial amplitude 0.05, fixed steps to
//! t = 20 against Δt = 0.005; the largest |c − c_ref| for Δt = 0.4, 0.2, 0.1, 0.05:
//! kBT = 0.21: M(cⁿ) 9.9e-3, 2.6e-3, 6.6e-4, 1.5e-4; extrapolated 9.9e-3, 2.7e-3, 6.8e-4, 1.7e-4
//! (both second order there); kBT = 0.1: M(cⁿ) 7.0e-2, 2.1e-2, 6.5e-3, 2.3e-3 (the ratio falls
//! to 2.8, first order showing), extrapolated 6.3e-2, 1.7e-2, 4.4e-3, 1.1e-3 (ratio 4.1), at the
//! same Newton and GMRES counts. Order 1 at kBT = 0.1: 1.9e-1, 1.1e-1, 5.8e-2 for 0.2, 0.1, 0.05.
//!
//! **What carries over from Chen, Wang, Wang & Wise.** L_M is a weighted graph Laplacian: the
//! unit operator's pair weights `w_ij` (V_i w_ij symmetric, W' ≤ 0) times ½(M_i + M_j), so V L_M
//! is symmetric and K_M is positive semi-definite in ⟨a, b⟩ = Σ V a b, its kernel the constants
//! when every pair weight is positive — which it is, as c stays inside (0, 1) and so M > 0. K_M
//! is then symmetric positive definite on mean-free vectors, and the step is the Euler–Lagrange
//! equation of the strictly convex `Φ(c) = ‖c − b‖²_{K_M⁻¹}/(2τ) + Σ V [f_vex(c) + g c] +
//! (κ'/2)⟨c, K c⟩` on the set of cⁿ's mass: one solution, strictly inside (0, 1) (the logarithm's
//! derivative is singular at 0 and 1, the H⁻¹ term's bounded on the bounded set), as in the
//! constant case. Energy stability at order 1: with a = c − cⁿ = Δt L_M μ, a mean-free,
//! `⟨a, K_M⁺ a⟩/Δt + ⟨μ, a⟩ = 0`, and `⟨μ, a⟩ ≥ F(c) − F(cⁿ)` (f_vex and the κ term convex,
//! f_cave concave), so `F(c) ≤ F(cⁿ) − ⟨a, K_M⁺ a⟩/Δt ≤ F(cⁿ)` for every Δt. Not covered: the
//! second-order energy proof, which uses a constant M (its Douglas–Dupont bound scales with M;
//! M_ref is the conservative choice), and a mobility that vanishes at some particle.
//!
//! **Newton in the primal form.** The constant-mobility solve works in the H⁻¹ form, which needs
//! K⁺ (the FFT has it); nothing here has K_M⁺. So Newton solves the residual
//! `r(c) = (c − b)/τ + K_M μ(c)` itself. Its Jacobian `J = I/τ + K_M (D + κ' K)`, D = diag f_vex''(c),
//! maps mean-free vectors to mean-free vectors and is not symmetric in any inner product at hand:
//! the Newton systems `J δ = −r` are solved by restarted flexible GMRES (`linsolve::gmres`) in
//! the V-weighted inner product, right-preconditioned by the constant-coefficient operator
//! `P₀ = I/τ + M_p K (d̄ + κ' K) = J₀/τ`, `J₀ = I − τ M_p d̄ L + τ M_p κ' L²`, which the scene's
//! solver (FFT, Fourier-banded, sparse direct, CG) inverts: `P₀⁻¹ y = τ J₀⁻¹ y`. `M_p d̄` is the
//! V-mean of M f_vex''(cⁿ) (= m0 kBT for the regular solution wherever M is taken at the particle's
//! own c, so a good constant everywhere), M_p the V-mean of M. On the rows where f_vex'' is so
//! large that J's diagonal exceeds P₀'s tenfold (a particle of c ≈ 10⁻⁹ next to an interface,
//! whose pairs with the interface carry M ≈ m0/8) the preconditioner is Jacobi, 1/J_ii, and P₀⁻¹
//! acts on the other rows' part of the vector (as the constant case's split preconditioner does).
//!
//! *Measured* (32 × 32, m0 = 4, orders and steps as named, GMRES iterations summed over the run,
//! user CPU time in brackets; machine shared, so times are rough): A = kBT 0.05 adaptive order 2 to t = 300, B = kBT 0.05
//! order 1 Δt = 10 to t = 1000, C = kBT 0.21 order 1 Δt = 100 to t = 3000.
//!
//! | preconditioner | A | B | C |
//! |---|---|---|---|
//! | M_p = mean M, Jacobi rows at 10× (chosen) | 214 k (12.8 s) | 141 k (9.0 s) | 1 020 |
//! | M_p = M_ref = m0/4 | 416 k (24.0 s) | 608 k (37.4 s) | 1 557 |
//! | Jacobi rows at 3× / 30× | 120 k / 358 k | 181 k / 282 k | 4 026 / 1 020 |
//! | no Jacobi rows | stopped after 5.8 M at t ≈ 100 | Newton fails at t = 120 | Newton fails at t = 300 |
//! | GMRES norm weighted by 1/(J_ii c(1−c))² | 186 k | Newton fails at t = 120 | 1 011 |
//!
//! **The damped update.** Steps that move no c by more than a quarter of its distance to 0 or 1
//! are taken whole. Otherwise along the curve `c_i(θ) = σ(s_i + θ Δs_i + λ(θ))` in logit space
//! s = ln(c/(1−c)), Δs_i = δ_i/(c_i(1−c_i)) capped at ±8, λ restoring the mass: its tangent at
//! θ = 0 is δ where no cap binds, every c stays inside (0, 1), and the logarithm's Newton model,
//! poor in c far from cⁿ, is exact in s. Armijo backtracking on the residual's V-norm, for which an
//! inexact Newton direction is a descent direction while GMRES's relative residual is below 1
//! (Eisenstat & Walker 1994); where the caps spoil descent, the straight step cut to 0.99 of the
//! distance to 0 or 1. With the straight step alone, the first Newton iterations of a Δt = 10 step
//! at kBT = 0.05 take θ ≈ 10⁻⁵ and a step needs 40 or more; case B then failed at t = 300, and
//! Δt = 100 at t = 800 (measured before the stagnation test below was added).
//!
//! **Converged**, as in the constant case: max |δ_i| / (c_i (1 − c_i)) ≤ `solver.newton_tol` for
//! the Newton update δ (changes within four ulps of c_i count as zero), or stagnation at
//! round-off (below). GMRES stops at 1e-2 of the residual (÷10 every 6 Newton iterations), 1e-3
//! once the last update was within √newton_tol: with 1e-1 there the updates hover at 1–2·10⁻⁸.
//! A step that does not converge fails, and the caller rejects it.
//!
//! **Where it fails.** Order 2 at large fixed steps in deep quenches (32 × 32, Δt = 10 or 100,
//! kBT = 0.1 or 0.05; fine at kBT = 0.21, and order 1 is fine everywhere): BDF2's b = cⁿ +
//! k(cⁿ − cⁿ⁻¹) falls below 0 or above 1 at particles whose c has just run to a phase, where M
//! is 10⁻⁸ and the flux cannot bring them back; the step's solution then has c ≈ e⁻⁴⁵⁰ there (which
//! Newton reaches, 8 in logit per iteration) or 1 − c ≈ e⁻⁴⁵⁰, below the double's resolution next
//! to 1 (1 − c ≥ 6·10⁻¹⁶ is enforced), where the residual cannot fall further and Newton stops
//! after 60 iterations with the step failed (exit 3 at a fixed step; adaptive steps are retried
//! smaller, which is how the default adaptive order 2 runs these quenches). A cap that doubles
//! while it binds got the particles near 0 there but not those near 1, and cost 28 % more GMRES
//! iterations at order 1 Δt = 10, so it is not used.

// Index loops over several equally long vectors read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use super::convex_splitting::SolveCost;
use crate::linsolve::gmres::{wnorm, Gmres};
use crate::linsolve::LinearSolver;
use crate::operators::MobilityLaplacian;
use crate::scene::Scene;

// The Newton–GMRES constants, shared with the ternary solver (`ternary_newton`).

/// Fraction of the distance to 0 and 1 a damped Newton step may go.
pub(super) const TO_BOUNDARY: f64 = 0.99;
pub(super) const MAX_NEWTON: u32 = 60;
/// Largest |δc_i| / (c_i(1−c_i)) for which the full Newton step is taken without a line search.
pub(super) const STRAIGHT: f64 = 0.25;
/// GMRES's relative residual at which it stops, tightened ÷10 every 6 Newton iterations.
pub(super) const GMRES_FORCING: f64 = 1e-2;
/// Once the last update was so small that the next one should already meet `newton_tol`.
pub(super) const VERIFY_FORCING: f64 = 1e-3;
/// Rows whose Jacobian diagonal exceeds the preconditioner's by this factor are Jacobi rows.
pub(super) const JACOBI_FACTOR: f64 = 10.0;
/// The largest change of logit(c) = ln(c/(1−c)) per Newton iteration at one particle.
pub(super) const LOGIT_STEP: f64 = 8.0;
/// Krylov vectors before a restart.
pub(super) const RESTART: usize = 40;
/// Preconditioner constants are rounded to this ladder (2^(k/4)) so that a direct solver's
/// factorisation cache is reused.
pub(super) const LADDER: f64 = 4.0;

/// The Newton–GMRES solver of a variable-mobility step, with its work space (allocated once).
pub(crate) struct MobilityNewton<'a> {
    op: MobilityLaplacian<'a>,
    gmres: Gmres,
    /// The composition M is taken at.
    cm: Vec<f64>,
    x: Vec<f64>,
    b: Vec<f64>,
    g: Vec<f64>,
    lx: Vec<f64>,
    mu: Vec<f64>,
    r: Vec<f64>,
    rhs: Vec<f64>,
    dvex: Vec<f64>,
    delta: Vec<f64>,
    xt: Vec<f64>,
    rt: Vec<f64>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    /// Diagonals of K_M and K_M K (`MobilityLaplacian::diagonals`, per step) and of K and K²
    /// (`Laplacian::unit_diagonals`, constant).
    km: Vec<f64>,
    kmk: Vec<f64>,
    kd: Vec<f64>,
    kkd: Vec<f64>,
    /// 1/J_ii on the Jacobi rows, 0 elsewhere.
    jac: Vec<f64>,
    sr: Vec<f64>,
    /// logit(c) and the capped logit step of the curved update.
    s: Vec<f64>,
    ds: Vec<f64>,
}

/// The state a step starts from: c, the level before it with the step from there (order 2),
/// and a start for Newton better than the history's extrapolation.
pub(crate) struct StepStart<'h> {
    pub c: &'h [f64],
    pub prev: Option<(&'h [f64], f64)>,
    pub guess: Option<&'h [f64]>,
}

/// The step's constants.
pub(crate) struct StepParams {
    pub order: u8,
    pub newton_tol: f64,
    pub max_krylov: usize,
    /// Douglas–Dupont A (order 2).
    pub dd: f64,
    pub total_volume: f64,
}

impl<'a> MobilityNewton<'a> {
    pub(crate) fn new(scene: &'a Scene) -> Option<Self> {
        let op = scene.mobility_operator()?;
        let n = scene.len();
        let z = || vec![0.0; n];
        let (mut kd, mut kkd) = (z(), z());
        scene.laplacian.unit_diagonals(&mut kd, &mut kkd);
        Some(MobilityNewton {
            op,
            gmres: Gmres::new(n, RESTART),
            cm: z(),
            x: z(),
            b: z(),
            g: z(),
            lx: z(),
            mu: z(),
            r: z(),
            rhs: z(),
            dvex: z(),
            delta: z(),
            xt: z(),
            rt: z(),
            t1: z(),
            t2: z(),
            km: z(),
            kmk: z(),
            kd,
            kkd,
            jac: z(),
            sr: z(),
            s: z(),
            ds: z(),
        })
    }

    /// `r = (x − b)/τ − L_M μ(x)`; `lx`, `mu` scratch.
    #[allow(clippy::too_many_arguments)]
    fn residual(
        scene: &Scene,
        op: &MobilityLaplacian,
        (tau, kappa): (f64, f64),
        x: &[f64],
        b: &[f64],
        g: &[f64],
        lx: &mut [f64],
        mu: &mut [f64],
        r: &mut [f64],
    ) {
        let fe = &*scene.free_energy;
        scene.laplacian.apply_serial(x, lx);
        for i in 0..x.len() {
            mu[i] = fe.vex_df(x[i]) + g[i] - kappa * lx[i];
        }
        op.apply_serial(mu, r);
        for i in 0..x.len() {
            r[i] = (x[i] - b[i]) / tau - r[i];
        }
    }

    /// One step of length `dt` from `c` (the level before it `prev`, reached by a step of the
    /// given length, for order 2) into `out`; Newton starts from `guess` when given.
    pub(crate) fn solve_step(
        &mut self,
        scene: &Scene,
        solver: &mut dyn LinearSolver,
        p: &StepParams,
        from: StepStart,
        dt: f64,
        out: &mut [f64],
    ) -> std::result::Result<SolveCost, String> {
        let StepStart { c, prev, guess } = from;
        let fe = &*scene.free_energy;
        let law = scene.mobility_law;
        let m_ref = scene.mobility;
        let v = &scene.volume[..];
        let n = c.len();
        let lap = &scene.laplacian;
        let total = p.total_volume;
        let newton_tol = p.newton_tol;
        // τ, k (b − cⁿ = k (cⁿ − cⁿ⁻¹)), the extrapolation weight ω of the concave part, κ'.
        let prev = prev.filter(|_| p.order == 2);
        let (tau, k, wex, kappa) = match prev {
            None => (dt, 0.0, 0.0, scene.kappa),
            Some((_, dt_prev)) => {
                let r = dt / dt_prev;
                let g0 = (1.0 + 2.0 * r) / (1.0 + r);
                (
                    dt / g0,
                    r * r / ((1.0 + r) * g0),
                    r,
                    scene.kappa + p.dd * dt * m_ref,
                )
            }
        };
        let dd_t = kappa - scene.kappa;
        let pc = prev.map(|q| q.0).unwrap_or(c);
        // M at cⁿ, or at the extrapolation kept within half of cⁿ's distance to 0 and 1.
        for i in 0..n {
            self.cm[i] = (c[i] + wex * (c[i] - pc[i])).clamp(0.5 * c[i], 0.5 * (1.0 + c[i]));
        }
        self.op.refresh(&self.cm, |c| law.at(c));
        self.op.diagonals(&self.kd, &mut self.km, &mut self.kmk);
        // g = f_cave'(extrapolated c) + A Δt M_ref L cⁿ (the Douglas–Dupont term's explicit half).
        lap.apply_serial(c, &mut self.lx);
        for i in 0..n {
            let ce = c[i] + wex * (c[i] - pc[i]);
            self.g[i] = fe.cave_df(ce) + dd_t * self.lx[i];
        }
        // Newton's start: the guess, or the extrapolation x = cⁿ + r (cⁿ − cⁿ⁻¹) when it moves
        // no c by more than half its distance to 0 or 1, else cⁿ.
        let mut r = prev.map_or(0.0, |(_, dt_prev)| dt / dt_prev);
        for i in 0..n {
            let (ci, x) = (c[i], c[i] + r * (c[i] - pc[i]));
            self.b[i] = ci + k * (ci - pc[i]);
            self.x[i] = x;
            if !(x >= 0.5 * ci && 1.0 - x >= 0.5 * (1.0 - ci)) {
                r = 0.0;
            }
        }
        match guess {
            Some(gs) => self.x.copy_from_slice(gs),
            None if r == 0.0 => self.x.copy_from_slice(c),
            None => {}
        }
        // The preconditioner: M_p d̄ the V-mean of M f_vex''(cⁿ), M_p the V-mean of M, both on a
        // ladder.
        let mobility = self.op.mobility();
        let (mut md, mut mm) = (0.0, 0.0);
        for i in 0..n {
            md += v[i] * mobility[i] * fe.vex_d2f(c[i]);
            mm += v[i] * mobility[i];
        }
        let ladder = |x: f64| 2f64.powf((x.log2() * LADDER).round() / LADDER);
        let mp = ladder(mm / total);
        let md = ladder(md / total);
        solver.prepare(tau * md, tau * mp * kappa)?;

        let mut cost = SolveCost::default();
        let params = (tau, kappa);
        Self::residual(
            scene,
            &self.op,
            params,
            &self.x,
            &self.b,
            &self.g,
            &mut self.lx,
            &mut self.mu,
            &mut self.r,
        );
        let mut stalls = 0;
        let mut last_err = f64::INFINITY;
        loop {
            if cost.newton >= MAX_NEWTON as u64 {
                return Err(format!(
                    "Newton did not converge in {MAX_NEWTON} iterations (solver.newton_tol = {newton_tol:e})"
                ));
            }
            cost.newton += 1;
            let forcing = if last_err * last_err <= newton_tol {
                VERIFY_FORCING
            } else {
                (GMRES_FORCING * 0.1f64.powi(((cost.newton - 1) / 6) as i32)).max(1e-10)
            };
            // D and the Jacobi rows.
            let mut rows = 0usize;
            for i in 0..n {
                let x = self.x[i];
                let d = fe.vex_d2f(x);
                self.dvex[i] = d;
                self.rhs[i] = -self.r[i];
                let jii = 1.0 / tau + self.km[i] * d + kappa * self.kmk[i];
                let pii = 1.0 / tau + md * self.kd[i] + mp * kappa * self.kkd[i];
                self.jac[i] = if jii > JACOBI_FACTOR * pii {
                    rows += 1;
                    1.0 / jii
                } else {
                    0.0
                };
            }
            let rnorm = wnorm(v, &self.r);
            let jacobi = rows > 0;
            // J z = z/τ − L_M (D z − κ' L z), and P₀⁻¹ y = τ J₀⁻¹ y (Jacobi rows aside).
            let (op, dvex, t1, t2) = (&self.op, &self.dvex, &mut self.t1, &mut self.t2);
            let apply = |z: &[f64], out: &mut [f64]| {
                lap.apply_serial(z, t1);
                for i in 0..n {
                    t2[i] = dvex[i] * z[i] - kappa * t1[i];
                }
                op.apply_serial(t2, out);
                for i in 0..n {
                    out[i] = z[i] / tau - out[i];
                }
                Ok(())
            };
            let (jac, sr) = (&self.jac, &mut self.sr);
            let precondition = |y: &[f64], out: &mut [f64]| {
                out.iter_mut().for_each(|o| *o = 0.0);
                if jacobi {
                    for i in 0..n {
                        sr[i] = if jac[i] > 0.0 { 0.0 } else { y[i] };
                    }
                    solver.solve(sr, out)?;
                } else {
                    solver.solve(y, out)?;
                }
                out.iter_mut().for_each(|o| *o *= tau);
                if jacobi {
                    for i in 0..n {
                        if jac[i] > 0.0 {
                            out[i] = jac[i] * y[i];
                        }
                    }
                }
                Ok(())
            };
            let st = self.gmres.solve(
                v,
                apply,
                precondition,
                &self.rhs,
                forcing,
                p.max_krylov,
                &mut self.delta,
            )?;
            cost.krylov += st.iterations;
            // Σ V δ = 0, restored in proportion to c(1 − c): a uniform shift of the round-off
            // size of the largest δ would be a large relative change where c is near 0.
            let (mut m, mut wsum) = (0.0, 0.0);
            for i in 0..n {
                m += v[i] * self.delta[i];
                wsum += v[i] * self.x[i] * (1.0 - self.x[i]);
            }
            for i in 0..n {
                self.delta[i] -= m / wsum * self.x[i] * (1.0 - self.x[i]);
            }
            // err: the convergence measure (changes within four ulps of c count as zero); big:
            // the same without that allowance, which decides whether the whole step is safe (four
            // ulps can be all the room c has below 1).
            let (mut err, mut big): (f64, f64) = (0.0, 0.0);
            for i in 0..n {
                let (x, dx) = (self.x[i], self.delta[i]);
                let sx = x * (1.0 - x);
                err = err.max((dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / sx);
                big = big.max(dx.abs() / sx);
            }
            if !err.is_finite() {
                return Err("Newton produced a non-finite update".into());
            }
            if err <= newton_tol {
                // Converged: the update is negligible; take it where that is safe.
                if big <= STRAIGHT {
                    for i in 0..n {
                        self.x[i] += self.delta[i];
                    }
                }
                break;
            }
            // The damped update. Small steps whole; otherwise along the curve
            // c_i(θ) = σ(s_i + θ Δs_i + λ(θ)) in logit space s = ln(c/(1−c)), Δs_i = δ_i/(c_i(1−c_i))
            // capped at ±LOGIT_STEP, λ restoring the mass: its tangent at θ = 0 is δ (where no cap
            // binds), every c stays inside (0, 1), and the logarithm's Newton model, poor in c
            // far from cⁿ, is exact in s. Armijo backtracking on the residual's norm (GMRES's own
            // norm, for which δ is a descent direction); where the caps spoil descent, the
            // straight step cut to the boundary.
            let mut theta: f64 = 1.0;
            let mut accepted = big <= STRAIGHT;
            if accepted {
                for i in 0..n {
                    self.xt[i] = self.x[i] + self.delta[i];
                }
                Self::residual(
                    scene,
                    &self.op,
                    params,
                    &self.xt,
                    &self.b,
                    &self.g,
                    &mut self.lx,
                    &mut self.mu,
                    &mut self.rt,
                );
            }
            if !accepted {
                let mut m0 = 0.0;
                for i in 0..n {
                    let x = self.x[i];
                    let sx = x * (1.0 - x);
                    self.s[i] = x.ln() - (1.0 - x).ln();
                    self.ds[i] = (self.delta[i] / sx).clamp(-LOGIT_STEP, LOGIT_STEP);
                    m0 += v[i] * x;
                }
                for _ in 0..30 {
                    // λ from Newton on the mass (monotone in λ).
                    let mut lam = 0.0;
                    for _ in 0..50 {
                        let (mut m, mut dm) = (0.0, 0.0);
                        for i in 0..n {
                            let c = sigmoid(self.s[i] + theta * self.ds[i] + lam);
                            self.xt[i] = c;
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
                        self.xt[i] = sigmoid(self.s[i] + theta * self.ds[i] + lam);
                    }
                    Self::residual(
                        scene,
                        &self.op,
                        params,
                        &self.xt,
                        &self.b,
                        &self.g,
                        &mut self.lx,
                        &mut self.mu,
                        &mut self.rt,
                    );
                    let rn = wnorm(v, &self.rt);
                    if rn <= (1.0 - 1e-4 * theta) * rnorm {
                        accepted = true;
                        break;
                    }
                    theta *= 0.5;
                }
            }
            if !accepted {
                theta = 1.0;
                for i in 0..n {
                    let (x, dx) = (self.x[i], self.delta[i]);
                    if dx < 0.0 {
                        theta = theta.min(TO_BOUNDARY * x / -dx);
                    } else if dx > 0.0 {
                        theta = theta.min(TO_BOUNDARY * (1.0 - x) / dx);
                    }
                }
                for _ in 0..40 {
                    for i in 0..n {
                        self.xt[i] = self.x[i] + theta * self.delta[i];
                    }
                    Self::residual(
                        scene,
                        &self.op,
                        params,
                        &self.xt,
                        &self.b,
                        &self.g,
                        &mut self.lx,
                        &mut self.mu,
                        &mut self.rt,
                    );
                    let rn = wnorm(v, &self.rt);
                    if rn <= (1.0 - 1e-4 * theta) * rnorm {
                        accepted = true;
                        break;
                    }
                    theta *= 0.5;
                }
            }
            if !accepted {
                // No step reduces the residual: at its round-off floor if the update asked for
                // is within √newton_tol (stagnation), else a failure.
                if err * err <= newton_tol {
                    cost.stalled = 1;
                    break;
                }
                return Err(format!(
                    "the line search on the Newton residual failed (GMRES relative residual {:.2e})",
                    st.relative
                ));
            }
            let mut applied: f64 = 0.0;
            for i in 0..n {
                applied = applied.max((self.xt[i] - self.x[i]).abs());
            }
            std::mem::swap(&mut self.x, &mut self.xt);
            std::mem::swap(&mut self.r, &mut self.rt);
            if self.x.iter().any(|&x| !(x > 0.0 && x < 1.0)) {
                return Err("Newton left (0, 1) despite damping".into());
            }
            last_err = err;
            // Stagnation at round-off: the update no longer changes any c by more than a few ulps
            // of 1 (only possible where 1 − c is at the level of 1e-8 and below); or full steps
            // that are already within √newton_tol no longer reduce the residual (by 10 % in each
            // of two iterations). The residual's floor is set by the particles next to 1 − 10⁻⁹,
            // whose c carries 7 digits of 1 − c: through the pair mobility it puts noise into
            // their neighbours' rows, which the Newton updates then chase at the level of 1e-16
            // in c, 1e-7 relative to a c of 10⁻⁹.
            let rn_new = wnorm(v, &self.r);
            let flat = theta == 1.0 && rn_new > 0.9 * rnorm && err * err <= newton_tol;
            if (theta == 1.0 && applied <= 16.0 * f64::EPSILON) || flat {
                stalls += 1;
                if stalls >= 2 {
                    cost.stalled = 1;
                    break;
                }
            } else {
                stalls = 0;
            }
        }
        // Exact mass: remove the round-off of the updates, in proportion to c(1 − c) so that no
        // particle is pushed to 0 or 1.
        let (mut missing, mut weight) = (0.0, 0.0);
        for i in 0..n {
            missing += v[i] * (c[i] - self.x[i]);
            weight += v[i] * self.x[i] * (1.0 - self.x[i]);
        }
        let shift = missing / weight;
        for i in 0..n {
            out[i] = self.x[i] + shift * self.x[i] * (1.0 - self.x[i]);
        }
        Ok(cost)
    }
}

/// 1/(1 + e^(−z)), with z limited so that the result stays strictly inside (0, 1) in floating
/// point (as in `convex_splitting`).
fn sigmoid(z: f64) -> f64 {
    let z = z.clamp(-700.0, 35.0);
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}
