//! The binary convex-splitting step under a variable mobility (`model.mobility = { kind =
//! "degenerate" }`, M(c) = m0 c(1−c)), in the primal form.
//!
//! **The scheme.** `M L` of the constant case becomes `L_M`, the operator of the seed's Eq. 17
//! with the pair mobility ½(M_i + M_j) (`operators::MobilityLaplacian`), frozen over the step: M
//! at cⁿ at order 1; at order 2 at the extrapolation (1+ω)cⁿ − ωcⁿ⁻¹ kept within half of cⁿ's
//! distance to 0 and 1 (so M > 0 at every particle; M(cⁿ) falls to first order where M varies
//! fast), with the Douglas–Dupont coefficient A Δt M_ref, M_ref = m0/4 the largest M. With
//! K_M = −L_M one step is `c − b = −τ K_M μ(c)`, τ = Δt/γ₀.
//!
//! **What carries over from Chen, Wang, Wang & Wise.** L_M is a weighted graph Laplacian: the
//! unit operator's pair weights `w_ij` (V_i w_ij symmetric, W' ≤ 0) times ½(M_i + M_j), so V L_M
//! is symmetric and K_M is positive semi-definite in ⟨a, b⟩ = Σ V a b, its kernel the constants
//! while every pair weight is positive, which it is, as c stays inside (0, 1). The step is then
//! the Euler–Lagrange equation of the strictly convex `Φ(c) = ‖c − b‖²_{K_M⁻¹}/(2τ) +
//! Σ V [f_vex(c) + g c] + (κ'/2)⟨c, K c⟩` on the set of cⁿ's mass: one solution, strictly inside
//! (0, 1). Energy stability at order 1: with a = c − cⁿ = Δt L_M μ, `⟨a, K_M⁺ a⟩/Δt + ⟨μ, a⟩ = 0`
//! and `⟨μ, a⟩ ≥ F(c) − F(cⁿ)`, so `F(c) ≤ F(cⁿ) − ⟨a, K_M⁺ a⟩/Δt` for every Δt. Not covered:
//! the second-order energy proof, which uses a constant M, and a mobility that vanishes at some
//! particle.
//!
//! **Newton in the primal form.** Nothing here has K_M⁺, so Newton solves the residual
//! `r(c) = (c − b)/τ + K_M μ(c)` itself. Its Jacobian `J = I/τ + K_M (D + κ' K)`, D = diag
//! f_vex''(c), is not symmetric in any inner product at hand: the Newton systems are solved by
//! restarted flexible GMRES (`linsolve::gmres`) in the V-weighted inner product,
//! right-preconditioned by the constant-coefficient operator `P₀ = I/τ + M_p K (d̄ + κ' K)`,
//! which the scene's solver inverts: `P₀⁻¹ y = τ J₀⁻¹ y` with `J₀ = I − τ M_p d̄ L + τ M_p κ' L²`,
//! `M_p d̄` the V-mean of M f_vex''(cⁿ) and M_p the V-mean of M. Rows where J's diagonal exceeds
//! P₀'s tenfold (a particle of c ≈ 10⁻⁹ next to an interface) are Jacobi rows, 1/J_ii.
//!
//! **The damped update.** Steps that move no c by more than a quarter of its distance to 0 or 1
//! are taken whole. Otherwise along the logit curve of the constant case (Δs capped at ±8, λ
//! restoring the mass), with Armijo backtracking on the residual's V-norm, for which an inexact
//! Newton direction is a descent direction while GMRES's relative residual is below 1 (Eisenstat
//! & Walker 1994); where the caps spoil descent, the straight step cut to 0.99 of the distance to
//! 0 or 1. The convergence test measures the Newton update (`Test::Proposed`).
//!
//! **Where it fails.** Order 2 at large fixed steps in deep quenches: BDF2's b = cⁿ + k(cⁿ − cⁿ⁻¹)
//! leaves [0, 1] at particles whose c has just run to a phase, where M is 10⁻⁸ and the flux
//! cannot bring them back; the step's solution then needs 1 − c below the double's resolution, the
//! residual cannot fall further and Newton fails (adaptive steps are retried smaller).

use super::{
    add, backtrack, binary_start, ladder, restore_mass, sigmoid, Bdf, Krylov, NewtonError,
    NewtonProblem, Size, SolveCost, Taken, Test, JACOBI_FACTOR, LOGIT_STEP, RESTART, TO_BOUNDARY,
};
use crate::linsolve::gmres::{wnorm, Gmres};
use crate::linsolve::LinearSolver;
use crate::operators::MobilityLaplacian;
use crate::scene::Scene;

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

    /// One step of length `dt` from `from` into `out`; Newton starts from its guess when given.
    pub(crate) fn solve_step(
        &mut self,
        scene: &Scene,
        solver: &mut dyn LinearSolver,
        p: &super::hm1::StepParams,
        from: StepStart,
        dt: f64,
        out: &mut [f64],
    ) -> Result<SolveCost, NewtonError> {
        let StepStart { c, prev, guess } = from;
        let (fe, law, v, n) = (
            &*scene.free_energy,
            scene.mobility_law,
            &scene.volume[..],
            c.len(),
        );
        let prev = prev.filter(|_| p.order == 2);
        let bdf = Bdf::new(dt, prev.map(|q| q.1));
        let tau = dt / bdf.g0;
        let kappa = scene.kappa
            + if bdf.second {
                p.dd * dt * scene.mobility
            } else {
                0.0
            };
        let dd_t = kappa - scene.kappa;
        let pc = prev.map(|q| q.0).unwrap_or(c);
        // M at cⁿ, or at the extrapolation kept within half of cⁿ's distance to 0 and 1.
        for i in 0..n {
            self.cm[i] = (c[i] + bdf.omega * (c[i] - pc[i])).clamp(0.5 * c[i], 0.5 * (1.0 + c[i]));
        }
        self.op.refresh(&self.cm, |c| law.at(c));
        self.op.diagonals(&self.kd, &mut self.km, &mut self.kmk);
        // g = f_cave'(extrapolated c) + A Δt M_ref L cⁿ (the Douglas–Dupont term's explicit half).
        scene.laplacian.apply_serial(c, &mut self.lx);
        for i in 0..n {
            let ce = c[i] + bdf.omega * (c[i] - pc[i]);
            self.g[i] = fe.cave_df(ce) + dd_t * self.lx[i];
        }
        binary_start(c, pc, bdf.k, bdf.omega, &mut self.b, &mut self.x);
        if let Some(gs) = guess {
            self.x.copy_from_slice(gs);
        }
        // The preconditioner: M_p d̄ the V-mean of M f_vex''(cⁿ), M_p the V-mean of M.
        let mobility = self.op.mobility();
        let (mut md, mut mm) = (0.0, 0.0);
        for i in 0..n {
            md += v[i] * mobility[i] * fe.vex_d2f(c[i]);
            mm += v[i] * mobility[i];
        }
        let (mp, md) = (ladder(mm / p.total_volume), ladder(md / p.total_volume));
        solver.prepare(tau * md, tau * mp * kappa)?;
        let mut problem = Problem {
            scene,
            solver,
            w: &mut *self,
            tau,
            kappa,
            md,
            mp,
            rnorm: 0.0,
            straight: p.newton.straight,
        };
        problem.residual_at_x();
        let cost = super::solve(&mut problem, &p.newton)?;
        restore_mass(v, c, &self.x, out);
        Ok(cost)
    }
}

/// One step's equation at the current iterate `w.x`, with its residual `w.r`.
struct Problem<'s, 'w, 'a> {
    scene: &'s Scene,
    solver: &'s mut dyn LinearSolver,
    w: &'w mut MobilityNewton<'a>,
    tau: f64,
    kappa: f64,
    /// The preconditioner's constants M_p d̄ and M_p.
    md: f64,
    mp: f64,
    /// ‖r‖ at the iterate.
    rnorm: f64,
    straight: f64,
}

impl Problem<'_, '_, '_> {
    /// `rt = (xt − b)/τ − L_M μ(xt)` and its norm.
    fn residual_at_xt(&mut self) -> f64 {
        let w = &mut *self.w;
        residual(
            self.scene,
            &w.op,
            (self.tau, self.kappa),
            &w.xt,
            &w.b,
            &w.g,
            (&mut w.lx, &mut w.mu),
            &mut w.rt,
        );
        wnorm(&self.scene.volume, &w.rt)
    }

    fn residual_at_x(&mut self) {
        let w = &mut *self.w;
        residual(
            self.scene,
            &w.op,
            (self.tau, self.kappa),
            &w.x,
            &w.b,
            &w.g,
            (&mut w.lx, &mut w.mu),
            &mut w.r,
        );
    }

    /// Along the logit curve, Armijo backtracking on ‖r‖; θ, or `None` when no point reduced it.
    fn curved_update(&mut self) -> Option<f64> {
        let v = &self.scene.volume[..];
        let w = &mut *self.w;
        let mut m0 = 0.0;
        for i in 0..w.x.len() {
            let x = w.x[i];
            let sx = x * (1.0 - x);
            w.s[i] = x.ln() - (1.0 - x).ln();
            w.ds[i] = (w.delta[i] / sx).clamp(-LOGIT_STEP, LOGIT_STEP);
            m0 += v[i] * x;
        }
        let rnorm = self.rnorm;
        backtrack(1.0, 30, |theta| {
            // λ from Newton on the mass (monotone in λ).
            let w = &mut *self.w;
            let mut lam = 0.0;
            for _ in 0..50 {
                let (mut m, mut dm) = (0.0, 0.0);
                for i in 0..w.x.len() {
                    let c = sigmoid(w.s[i] + theta * w.ds[i] + lam);
                    w.xt[i] = c;
                    m += v[i] * c;
                    dm += v[i] * c * (1.0 - c);
                }
                let step = (m0 - m) / dm;
                lam += step;
                if step.abs() <= 1e-15 * (1.0 + lam.abs()) {
                    break;
                }
            }
            for i in 0..w.x.len() {
                w.xt[i] = sigmoid(w.s[i] + theta * w.ds[i] + lam);
            }
            self.residual_at_xt() <= (1.0 - 1e-4 * theta) * rnorm
        })
    }

    /// The straight step cut at `TO_BOUNDARY` of the distance to 0 or 1, Armijo backtracking.
    fn straight_update(&mut self) -> Option<f64> {
        let w = &*self.w;
        let mut theta: f64 = 1.0;
        for i in 0..w.x.len() {
            let (x, dx) = (w.x[i], w.delta[i]);
            if dx < 0.0 {
                theta = theta.min(TO_BOUNDARY * x / -dx);
            } else if dx > 0.0 {
                theta = theta.min(TO_BOUNDARY * (1.0 - x) / dx);
            }
        }
        let rnorm = self.rnorm;
        backtrack(theta, 40, |theta| {
            let w = &mut *self.w;
            for i in 0..w.x.len() {
                w.xt[i] = w.x[i] + theta * w.delta[i];
            }
            self.residual_at_xt() <= (1.0 - 1e-4 * theta) * rnorm
        })
    }
}

impl NewtonProblem for Problem<'_, '_, '_> {
    const TEST: Test = Test::Proposed;
    const DOMAIN: &'static str = "(0, 1)";

    /// D = f_vex''(x), the Jacobi rows and −r.
    fn linearise(&mut self) -> Result<(), NewtonError> {
        let (fe, w, tau, kappa) = (&*self.scene.free_energy, &mut *self.w, self.tau, self.kappa);
        for i in 0..w.x.len() {
            let d = fe.vex_d2f(w.x[i]);
            w.dvex[i] = d;
            w.rhs[i] = -w.r[i];
            let jii = 1.0 / tau + w.km[i] * d + kappa * w.kmk[i];
            let pii = 1.0 / tau + self.md * w.kd[i] + self.mp * kappa * w.kkd[i];
            w.jac[i] = if jii > JACOBI_FACTOR * pii {
                1.0 / jii
            } else {
                0.0
            };
        }
        self.rnorm = wnorm(&self.scene.volume, &w.r);
        Ok(())
    }

    fn solve(&mut self, forcing: f64, max: usize) -> Result<Krylov, NewtonError> {
        let (v, lap, tau, kappa) = (
            &self.scene.volume[..],
            &self.scene.laplacian,
            self.tau,
            self.kappa,
        );
        let w = &mut *self.w;
        let n = w.x.len();
        let jacobi = w.jac.iter().any(|&j| j > 0.0);
        // J z = z/τ − L_M (D z − κ' L z), and P₀⁻¹ y = τ J₀⁻¹ y (Jacobi rows aside).
        let (op, dvex, t1, t2) = (&w.op, &w.dvex, &mut w.t1, &mut w.t2);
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
        let (jac, sr, solver) = (&w.jac, &mut w.sr, &mut *self.solver);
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
        let st = w
            .gmres
            .solve(v, apply, precondition, &w.rhs, forcing, max, &mut w.delta)?;
        // Σ V δ = 0, restored in proportion to c(1 − c): a uniform shift of the round-off size
        // of the largest δ would be a large relative change where c is near 0.
        let (mut m, mut wsum) = (0.0, 0.0);
        for i in 0..n {
            m += v[i] * w.delta[i];
            wsum += v[i] * w.x[i] * (1.0 - w.x[i]);
        }
        for i in 0..n {
            w.delta[i] -= m / wsum * w.x[i] * (1.0 - w.x[i]);
        }
        Ok(Krylov {
            iterations: st.iterations,
            relative: st.relative,
        })
    }

    fn size(&mut self) -> Size {
        Size::binary(&self.w.x, &self.w.delta)
    }

    fn take_whole(&mut self) {
        add(&mut self.w.x, &self.w.delta);
    }

    fn damp(&mut self, size: Size) -> Result<Option<Taken>, NewtonError> {
        let theta = if size.big <= self.straight {
            let w = &mut *self.w;
            for i in 0..w.x.len() {
                w.xt[i] = w.x[i] + w.delta[i];
            }
            self.residual_at_xt();
            Some(1.0)
        } else {
            self.curved_update().or_else(|| self.straight_update())
        };
        let Some(theta) = theta else {
            return Ok(None);
        };
        let w = &mut *self.w;
        let mut applied: f64 = 0.0;
        for i in 0..w.x.len() {
            applied = applied.max((w.xt[i] - w.x[i]).abs());
        }
        std::mem::swap(&mut w.x, &mut w.xt);
        std::mem::swap(&mut w.r, &mut w.rt);
        let after = wnorm(&self.scene.volume, &w.r);
        Ok(Some(Taken {
            theta,
            applied,
            err: size.err,
            residual: Some((self.rnorm, after)),
        }))
    }

    fn inside(&self) -> bool {
        self.w.x.iter().all(|&x| x > 0.0 && x < 1.0)
    }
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
    (lx, mu): (&mut [f64], &mut [f64]),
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
