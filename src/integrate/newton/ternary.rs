//! The ternary convex-splitting step (`model::FloryHugginsTernary`), in the primal form: the two
//! fields (φ_P, φ_N) as one vector of 2N values (φ_P at every particle, then φ_N).
//!
//! **The step.** With the exchange potentials μ_a = f_vex,a(φ) + g_a − κ'_a L φ_a (a = P, N) and
//! the fluxes' operator (L_M μ)_a = Σ_b L_{M_ab} μ_b (the seed's Eq. 17 per pair of fields, with
//! the pair mean of M):
//!
//! - order 1: `(φ − φⁿ)/Δt = L_M μ(φ)`, g = f_cave'(φⁿ), M at φⁿ;
//! - order 2: variable-step BDF2 as the binary scheme (`super::mobility`), the concave part at
//!   the extrapolation (1+ω)φⁿ − ωφⁿ⁻¹, the Douglas–Dupont term A Δt M_ref L(φ − φⁿ) with
//!   A = ℓ²/16, ℓ the largest |eigenvalue| of f_cave's constant Hessian.
//!
//! f_vex is the entropy plus A_χ|φ|² (`FloryHugginsTernary::stabilization`, zero when the χ part is
//! concave), f_cave the rest; f_cave's Hessian is constant, so its explicit part is exact for a
//! linear extrapolation.
//!
//! **Why it is energy stable at order 1 for any Δt.** V L_{M_ab} is symmetric, and
//! Σ_ab ⟨u_a, L_{M_ab} u_b⟩ = −½ Σ_ij V_i w_ij Σ_ab M̄_ab,ij (u_a,j − u_a,i)(u_b,j − u_b,i) ≤ 0
//! because every pair mean M̄_ij of positive semi-definite matrices is positive semi-definite
//! (both mobility forms are, at every composition inside the simplex). With a = φ − φⁿ = Δt L_M μ,
//! ⟨μ, a⟩ = Δt Σ_ab ⟨μ_a, L_{M_ab} μ_b⟩ ≤ 0, and ⟨μ, a⟩ ≥ F(φ) − F(φⁿ) (f_vex and the κ terms
//! convex, f_cave concave), so F never rises. Positivity: the entropy's gradient is singular on
//! every edge of the simplex while the rest is bounded, so the step's solution lies strictly
//! inside (the argument of Chen, Wang, Wang & Wise, and of Dong, Wang, Wise & Zhang for the
//! ternary form); the damped Newton below never leaves the simplex.
//!
//! **Newton in the primal form.** `r(φ) = (φ − b)/τ − L_M μ(φ)`, Jacobian
//! `J z = z/τ − L_M (H z − κ' L z)` with H the 2×2 Hessian of f_vex at each particle. GMRES
//! (`linsolve::gmres`, V-weighted) solves `J δ = −r`, right-preconditioned by the
//! constant-coefficient operator `I/τ − L (A − B L)` with A the V-mean of M H at φⁿ and B the
//! V-mean of M times diag(κ'): coupled, the 2×2 system per Fourier mode, where the solver has it
//! (the FFT); otherwise one solve per field with the diagonal entries (Fourier-banded, direct),
//! which leaves out the coupling of the fields in the second-order part. Particles where J's
//! diagonal exceeds the preconditioner's tenfold (a fraction near 0 next to an interface) get the
//! inverse of their own 2×2 block of J instead.
//!
//! **The damped update.** Steps that move no fraction (φ_P, φ_S, φ_N) by more than a quarter of
//! its distance to 0 and 1 are taken whole. Otherwise along the curve φ_i(θ) = σ(y_i + θΔy_i + λ(θ)),
//! y the log-ratios (ln φ_P/φ_S, ln φ_N/φ_S), Δy_i the image of δ_i under the inverse of
//! dφ/dy (capped at 8 in each component), σ the map back to the simplex and λ ∈ R² restoring
//! both masses: its tangent at θ = 0 is δ where no cap binds, and every φ stays inside the
//! simplex. Armijo backtracking on the residual's V-norm; where it fails, the straight step cut to
//! 0.99 of the distance to the simplex's edges. After a curved update, the particles it moved
//! that far have their own equations solved with their neighbours held (`settle_dilute`).
//!
//! The convergence test measures the Newton update over the three fractions (`Test::Proposed`),
//! with the engine's contraction estimate and the loose last update on
//! (`NewtonOptions::for_ternary`).

// Index loops over several equally long vectors read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use super::{
    add, backtrack, ladder, Bdf, Krylov, NewtonError, NewtonOptions, NewtonProblem, Size,
    SolveCost, Taken, Test, JACOBI_FACTOR, LOGIT_STEP as LOG_RATIO_STEP, RESTART, TO_BOUNDARY,
};
use crate::config::TernaryMobility;
use crate::integrate::newton;
use crate::linsolve::gmres::{wnorm, Gmres, GmresStats};
use crate::linsolve::{LinearSolver, SolveError};
use crate::model::{Composition, Split};
use crate::operators::{Laplacian, MobilityLaplacian};
use crate::scene::TernaryScene;
use rayon::prelude::*;

/// The fluxes' operator (L_M μ)_a = Σ_b L_{M_ab} μ_b.
enum Flux<'a> {
    /// A constant M: M_ab L.
    Constant([[f64; 2]; 2]),
    /// M(φ): the pair operators of M_PP, M_PN, M_NN.
    Variable(Box<[MobilityLaplacian<'a>; 3]>),
}

impl Flux<'_> {
    /// `out = L_M mu` (both 2N); `t` scratch of 2N; rows in parallel when `par`.
    fn apply(&self, lap: &Laplacian, mu: &[f64], out: &mut [f64], t: &mut [f64], par: bool) {
        let n = mu.len() / 2;
        let (mp, mn) = mu.split_at(n);
        let (op, on) = out.split_at_mut(n);
        let (tp, tn) = t.split_at_mut(n);
        match self {
            Flux::Constant(m) => {
                lap.apply_rows(mp, tp, par);
                lap.apply_rows(mn, tn, par);
                for i in 0..n {
                    op[i] = m[0][0] * tp[i] + m[0][1] * tn[i];
                    on[i] = m[1][0] * tp[i] + m[1][1] * tn[i];
                }
            }
            Flux::Variable(ops) => {
                let [pp, pn, nn] = &**ops;
                MobilityLaplacian::apply_pair([pp, pn, nn], [mp, mn], [op, on], par);
            }
        }
    }
}

/// The step's constants.
pub(crate) struct StepParams {
    pub order: u8,
    pub newton: NewtonOptions,
    /// Douglas–Dupont A (order 2) and the reference mobility it is scaled by.
    pub dd: f64,
    pub m_ref: f64,
    pub total_volume: f64,
}

/// The state a step starts from: φ (2N), the level before it with the step from there (order 2),
/// a start for Newton better than the history's extrapolation, and the thermal noise's increment
/// (`thermal_noise`; order 1), added to the right-hand side.
#[derive(Clone, Copy)]
pub(crate) struct StepStart<'h> {
    pub phi: &'h [f64],
    pub prev: Option<(&'h [f64], f64)>,
    pub guess: Option<&'h [f64]>,
    pub noise: Option<&'h [f64]>,
}

/// The Newton–GMRES solver of a ternary step, with its work space (allocated once).
pub(crate) struct TernaryNewton<'a> {
    flux: Flux<'a>,
    gmres: Gmres,
    /// V twice, the weights of GMRES's inner product on 2N vectors.
    v2: Vec<f64>,
    /// M_PP, M_PN, M_NN at each particle (variable mobility), 3N.
    m: Vec<f64>,
    /// Diagonals of K_{M_ab} and K_{M_ab} K for ab = PP, PN, NN (3N each), of K and K² (N each).
    km: Vec<f64>,
    kmk: Vec<f64>,
    kd: Vec<f64>,
    kkd: Vec<f64>,
    /// H of f_vex at each particle: H_PP, H_PN, H_NN (3N).
    h: Vec<f64>,
    /// The inverse 2×2 blocks of the Jacobi particles (4N; zero elsewhere) and their flags.
    jinv: Vec<f64>,
    jacobi: Vec<bool>,
    // 2N vectors.
    x: Vec<f64>,
    b: Vec<f64>,
    g: Vec<f64>,
    mu: Vec<f64>,
    r: Vec<f64>,
    rhs: Vec<f64>,
    delta: Vec<f64>,
    xt: Vec<f64>,
    rt: Vec<f64>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    t3: Vec<f64>,
    sr: Vec<f64>,
    y: Vec<f64>,
    dy: Vec<f64>,
    /// The per-task sums of the curved update's mass constraint, the per-task largest sizes of
    /// an update, and whether a task settled a particle (`in_tasks`).
    partial: Vec<[f64; 6]>,
    sizes: Vec<[f64; 2]>,
    settled: Vec<bool>,
    /// Whether the operators run their rows in parallel: for a solve that has the machine to
    /// itself (fixed steps, an adaptive attempt's second half step). Bitwise the same either way.
    pub(crate) parallel: bool,
}

impl<'a> TernaryNewton<'a> {
    pub(crate) fn new(scene: &'a TernaryScene) -> Self {
        let n = scene.len();
        let flux = match scene.mobility {
            TernaryMobility::Scalar(m) => Flux::Constant([[m, 0.0], [0.0, m]]),
            TernaryMobility::Matrix(m) => Flux::Constant(m),
            TernaryMobility::Composition { .. } => Flux::Variable(Box::new(
                [0, 1, 2].map(|_| MobilityLaplacian::for_pair_product(&scene.laplacian)),
            )),
        };
        let z = |k: usize| vec![0.0; k * n];
        let mut kd = z(1);
        let mut kkd = z(1);
        scene.laplacian.unit_diagonals(&mut kd, &mut kkd);
        TernaryNewton {
            flux,
            gmres: Gmres::new(2 * n, RESTART),
            v2: [&scene.volume[..], &scene.volume[..]].concat(),
            m: z(3),
            km: z(3),
            kmk: z(3),
            kd,
            kkd,
            h: z(3),
            jinv: z(4),
            jacobi: vec![false; n],
            x: z(2),
            b: z(2),
            g: z(2),
            mu: z(2),
            r: z(2),
            rhs: z(2),
            delta: z(2),
            xt: z(2),
            rt: z(2),
            t1: z(2),
            t2: z(2),
            t3: z(2),
            sr: z(2),
            y: z(2),
            dy: z(2),
            partial: Vec::new(),
            sizes: Vec::new(),
            settled: Vec::new(),
            parallel: false,
        }
    }

    /// M at φ (2N): the pair operators and the diagonals of K_{M_ab}, K_{M_ab} K.
    fn refresh_mobility(&mut self, scene: &TernaryScene, phi: &[f64]) {
        let n = scene.len();
        match &mut self.flux {
            Flux::Constant(m) => {
                for (k, mab) in [m[0][0], m[0][1], m[1][1]].into_iter().enumerate() {
                    for i in 0..n {
                        self.m[k * n + i] = mab;
                        self.km[k * n + i] = mab * self.kd[i];
                        self.kmk[k * n + i] = mab * self.kkd[i];
                    }
                }
            }
            Flux::Variable(ops) => {
                for i in 0..n {
                    let m = scene
                        .mobility
                        .at(&Composition::from_pn([phi[i], phi[n + i]]));
                    self.m[i] = m[0][0];
                    self.m[n + i] = m[0][1];
                    self.m[2 * n + i] = m[1][1];
                }
                for (k, op) in ops.iter_mut().enumerate() {
                    op.refresh(&self.m[k * n..(k + 1) * n], |m| m);
                    let (km, kmk) = (
                        &mut self.km[k * n..(k + 1) * n],
                        &mut self.kmk[k * n..(k + 1) * n],
                    );
                    op.diagonals(&self.kd, km, kmk);
                }
            }
        }
    }

    /// `r = (x − b)/τ − L_M μ(x)`, with μ(x) into `mu`.
    #[allow(clippy::too_many_arguments)]
    fn residual(
        scene: &TernaryScene,
        (flux, par): (&Flux, bool),
        (tau, kappa): (f64, [f64; 2]),
        x: &[f64],
        b: &[f64],
        g: &[f64],
        mu: &mut [f64],
        r: &mut [f64],
        t: (&mut [f64], &mut [f64]),
    ) {
        let n = scene.len();
        let split = scene.free_energy.split();
        let (lx, t) = t;
        scene.laplacian.apply_rows(&x[..n], &mut lx[..n], par);
        scene.laplacian.apply_rows(&x[n..], &mut lx[n..], par);
        let lx = &*lx;
        in_tasks(par, mu, &mut Vec::new(), |first, mu_p, mu_n| {
            for (k, (mu_p, mu_n)) in mu_p.iter_mut().zip(mu_n).enumerate() {
                let i = first + k;
                let v = split.vex_mu_at(&Composition::from_pn([x[i], x[n + i]]));
                *mu_p = v[0] + g[i] - kappa[0] * lx[i];
                *mu_n = v[1] + g[n + i] - kappa[1] * lx[n + i];
            }
        });
        flux.apply(&scene.laplacian, mu, r, t, par);
        in_tasks(par, r, &mut Vec::new(), |first, r_p, r_n| {
            let len = r_p.len();
            for (first, r) in [(first, r_p), (n + first, r_n)] {
                let (x, b) = (&x[first..first + len], &b[first..first + len]);
                for ((r, x), b) in r.iter_mut().zip(x).zip(b) {
                    *r = (x - b) / tau - *r;
                }
            }
        });
    }

    /// One step of length `dt` into `out` (2N).
    pub(crate) fn solve_step(
        &mut self,
        scene: &TernaryScene,
        solvers: &mut [Box<dyn LinearSolver + 'a>; 2],
        p: &StepParams,
        from: StepStart,
        dt: f64,
        out: &mut [f64],
    ) -> Result<SolveCost, NewtonError> {
        let StepStart {
            phi,
            prev,
            guess,
            noise,
        } = from;
        let n = scene.len();
        let v = &scene.volume[..];
        let prev = prev.filter(|_| p.order == 2);
        let bdf = Bdf::new(dt, prev.map(|q| q.1));
        let (tau, k, w) = (dt / bdf.g0, bdf.k, bdf.omega);
        let dd_t = if bdf.second { p.dd * dt * p.m_ref } else { 0.0 };
        let kappa = [scene.kappa[0] + dd_t, scene.kappa[1] + dd_t];
        let pp = prev.map(|q| q.0).unwrap_or(phi);
        self.freeze(scene, (phi, pp), w, dd_t);
        // b, and Newton's start: the guess, the extrapolation when it stays well inside, or φⁿ.
        let r = w;
        let mut extrapolate = r > 0.0;
        for i in 0..2 * n {
            self.b[i] = phi[i] + k * (phi[i] - pp[i]);
            self.x[i] = phi[i] + r * (phi[i] - pp[i]);
        }
        if let Some(xi) = noise {
            self.b.iter_mut().zip(xi).for_each(|(b, x)| *b += x);
        }
        for i in 0..n {
            let now = Composition::from_pn([phi[i], phi[n + i]]);
            extrapolate &= half_inside(&Composition::from_pn([self.x[i], self.x[n + i]]), &now);
        }
        match guess {
            Some(gs) => self.x.copy_from_slice(gs),
            None if noise.is_some() => noisy_start(v, phi, &self.b, &mut self.x),
            None if !extrapolate => self.x.copy_from_slice(phi),
            None => {}
        }
        let (md, mm, coupled) =
            self.prepare_preconditioner(scene, solvers, phi, p.total_volume, (tau, kappa))?;
        let mut problem = Problem {
            scene,
            solvers,
            w: &mut *self,
            tau,
            kappa,
            md,
            mm,
            coupled,
            rnorm: 0.0,
            options: &p.newton,
        };
        problem.residual_at_x();
        let cost = newton::solve(&mut problem, &p.newton)?;
        self.restore_masses(v, phi, out);
        Ok(cost)
    }

    /// What the step holds fixed: M at φⁿ, or at the extrapolation φⁿ + ω (φⁿ − φⁿ⁻¹) where it
    /// stays well inside the simplex; and g = f_cave'(extrapolated φ) + Δt A M_ref L φⁿ.
    fn freeze(&mut self, scene: &TernaryScene, (phi, pp): (&[f64], &[f64]), w: f64, dd_t: f64) {
        let (n, lap, split) = (scene.len(), &scene.laplacian, scene.free_energy.split());
        let par = self.parallel;
        in_tasks(par, &mut self.xt, &mut Vec::new(), |first, xp, xn| {
            for (k, (xp, xn)) in xp.iter_mut().zip(xn).enumerate() {
                let i = first + k;
                let now = Composition::from_pn([phi[i], phi[n + i]]);
                let ex = Composition::from_pn([
                    phi[i] + w * (phi[i] - pp[i]),
                    phi[n + i] + w * (phi[n + i] - pp[n + i]),
                ]);
                let c = if half_inside(&ex, &now) { ex } else { now };
                (*xp, *xn) = (c.p, c.n);
            }
        });
        let m_at = std::mem::take(&mut self.xt);
        self.refresh_mobility(scene, &m_at);
        self.xt = m_at;
        lap.apply_rows(&phi[..n], &mut self.t1[..n], par);
        lap.apply_rows(&phi[n..], &mut self.t1[n..], par);
        let t1 = &self.t1;
        in_tasks(par, &mut self.g, &mut Vec::new(), |first, gp, gn| {
            for (k, (gp, gn)) in gp.iter_mut().zip(gn).enumerate() {
                let i = first + k;
                let ex = [
                    phi[i] + w * (phi[i] - pp[i]),
                    phi[n + i] + w * (phi[n + i] - pp[n + i]),
                ];
                let cave = split.cave_mu_at(&Composition::from_pn(ex));
                *gp = cave[0] + dd_t * t1[i];
                *gn = cave[1] + dd_t * t1[n + i];
            }
        });
    }

    /// The preconditioner's constants: the V-means of M H (H of f_vex at φⁿ) and of M; the
    /// coupled system where the solver has one (the FFT), else one solve per field. Returns the
    /// per-field constants M_aa H_aa and M_aa (for the Jacobi test) and whether it is coupled.
    fn prepare_preconditioner(
        &self,
        scene: &TernaryScene,
        solvers: &mut [Box<dyn LinearSolver + 'a>; 2],
        phi: &[f64],
        total: f64,
        (tau, kappa): (f64, [f64; 2]),
    ) -> Result<([f64; 2], [f64; 2], bool), NewtonError> {
        let (n, v, split) = (scene.len(), &scene.volume[..], scene.free_energy.split());
        let (mut mh, mut mbar, mut diag) = ([[0.0; 2]; 2], [[0.0; 2]; 2], [0.0; 2]);
        for i in 0..n {
            let hv = split.vex_hessian_at(&Composition::from_pn([phi[i], phi[n + i]]));
            let m = [
                [self.m[i], self.m[n + i]],
                [self.m[n + i], self.m[2 * n + i]],
            ];
            for a in 0..2 {
                for b in 0..2 {
                    mh[a][b] += v[i] * (m[a][0] * hv[0][b] + m[a][1] * hv[1][b]);
                    mbar[a][b] += v[i] * m[a][b];
                }
                diag[a] += v[i] * m[a][a] * hv[a][a];
            }
        }
        // Per field M_aa H_aa, never negative (M_aa ≥ 0, H_aa > 0), where (M H)_aa can be: a
        // constant M = [[1, −2], [−2, 5]] at (0.2, 0.4) has (M H)_PP = −2.25.
        let md = diag.map(|x| ladder(x / total));
        let mm = [ladder(mbar[0][0] / total), ladder(mbar[1][1] / total)];
        let a = mh.map(|row| row.map(|x| tau * x / total));
        let b = [0, 1].map(|r| [0, 1].map(|c| tau * mbar[r][c] / total * kappa[c]));
        // Coupled only where the coupling matters (the off-diagonal product at least 1e-3 of the
        // diagonal one): where it does not, solving the fields apart loses nothing, and with
        // φ_N = 1e-8 (A_NN/A_PP ≈ 1e8) the coupled solve stalled Newton at a residual of 1e-6.
        let coupling = (a[0][1] * a[1][0]).abs() >= 1e-3 * (a[0][0] * a[1][1]).abs();
        let coupled = coupling && solvers[0].prepare_coupled(a, b);
        if !coupled {
            for f in 0..2 {
                solvers[f].prepare(tau * md[f], tau * mm[f] * kappa[f])?;
            }
        }
        Ok((md, mm, coupled))
    }

    /// `out` = x with both masses restored to φⁿ's, in proportion to φ_a φ_S (the updates'
    /// round-off).
    fn restore_masses(&mut self, v: &[f64], phi: &[f64], out: &mut [f64]) {
        let n = v.len();
        for i in 0..2 * n {
            self.delta[i] = phi[i] - self.x[i];
        }
        let (mut missing, mut weight) = ([0.0; 2], [0.0; 2]);
        for i in 0..n {
            let s = 1.0 - self.x[i] - self.x[n + i];
            for a in 0..2 {
                missing[a] += v[i] * self.delta[a * n + i];
                weight[a] += v[i] * self.x[a * n + i] * s;
            }
        }
        for i in 0..n {
            let s = 1.0 - self.x[i] - self.x[n + i];
            for a in 0..2 {
                let j = a * n + i;
                out[j] = self.x[j] + missing[a] / weight[a] * self.x[j] * s;
            }
        }
    }

    /// GMRES on `J δ = rhs` into `delta`; or, with `correct`, on `J e = rhs − J δ` to
    /// `tol` of ‖rhs‖ (`rnorm`) with δ += e (`y`, `dy` are free here). Returns its stats, with the
    /// correction's product counted in its iterations.
    #[allow(clippy::too_many_arguments)]
    fn krylov(
        &mut self,
        lap: &Laplacian,
        solvers: &mut [Box<dyn LinearSolver + 'a>; 2],
        (tau, kappa, coupled): (f64, [f64; 2], bool),
        (tol, max): (f64, usize),
        correct: Option<f64>,
    ) -> Result<GmresStats, SolveError> {
        let n = self.x.len() / 2;
        let any_jacobi = self.jacobi.iter().any(|&j| j);
        let (flux, h, t1, t2, t3, par) = (
            &self.flux,
            &self.h,
            &mut self.t1,
            &mut self.t2,
            &mut self.t3,
            self.parallel,
        );
        let mut apply = |z: &[f64], out: &mut [f64]| {
            lap.apply_rows(&z[..n], &mut t1[..n], par);
            lap.apply_rows(&z[n..], &mut t1[n..], par);
            let t1 = &*t1;
            in_tasks(par, t2, &mut Vec::new(), |first, t2_p, t2_n| {
                for (k, (t2_p, t2_n)) in t2_p.iter_mut().zip(t2_n).enumerate() {
                    let i = first + k;
                    let (zp, zn) = (z[i], z[n + i]);
                    *t2_p = h[i] * zp + h[n + i] * zn - kappa[0] * t1[i];
                    *t2_n = h[n + i] * zp + h[2 * n + i] * zn - kappa[1] * t1[n + i];
                }
            });
            flux.apply(lap, t2, out, t3, par);
            in_tasks(par, out, &mut Vec::new(), |first, out_p, out_n| {
                let len = out_p.len();
                for (first, out) in [(first, out_p), (n + first, out_n)] {
                    for (o, z) in out.iter_mut().zip(&z[first..first + len]) {
                        *o = z / tau - *o;
                    }
                }
            });
            Ok(())
        };
        let (jacobi, jinv, sr) = (&self.jacobi, &self.jinv, &mut self.sr);
        let mut precondition = |y: &[f64], out: &mut [f64]| {
            // The Jacobi particles' rows left out of the solve's right-hand side.
            let src: &[f64] = if any_jacobi {
                in_tasks(par, sr, &mut Vec::new(), |first, sr_p, sr_n| {
                    for (k, (sr_p, sr_n)) in sr_p.iter_mut().zip(sr_n).enumerate() {
                        let i = first + k;
                        let keep = !jacobi[i];
                        *sr_p = if keep { y[i] } else { 0.0 };
                        *sr_n = if keep { y[n + i] } else { 0.0 };
                    }
                });
                sr
            } else {
                y
            };
            // From zero: an iterative solver starts from `out`, which holds an older vector.
            in_tasks(par, out, &mut Vec::new(), |_, op, on| {
                op.fill(0.0);
                on.fill(0.0);
            });
            if coupled {
                solvers[0].solve_coupled(src, out)?;
            } else {
                let (sp, sn) = src.split_at(n);
                let (op, on) = out.split_at_mut(n);
                solvers[0].solve(sp, op)?;
                solvers[1].solve(sn, on)?;
            }
            in_tasks(par, out, &mut Vec::new(), |first, op, on| {
                for (k, (op, on)) in op.iter_mut().zip(on).enumerate() {
                    let i = first + k;
                    if any_jacobi && jacobi[i] {
                        let j = &jinv[4 * i..4 * i + 4];
                        *op = j[0] * y[i] + j[1] * y[n + i];
                        *on = j[2] * y[i] + j[3] * y[n + i];
                    } else {
                        *op *= tau;
                        *on *= tau;
                    }
                }
            });
            Ok(())
        };
        let Some(rnorm) = correct else {
            return self.gmres.solve(
                &self.v2,
                &mut apply,
                &mut precondition,
                &self.rhs,
                tol,
                max,
                &mut self.delta,
            );
        };
        apply(&self.delta, &mut self.y)?;
        for (y, r) in self.y.iter_mut().zip(&self.rhs) {
            *y = r - *y;
        }
        let scale = wnorm(&self.v2, &self.y) / rnorm;
        let mut st = self.gmres.solve(
            &self.v2,
            &mut apply,
            &mut precondition,
            &self.y,
            tol / scale,
            max,
            &mut self.dy,
        )?;
        st.iterations += 1;
        for (d, e) in self.delta.iter_mut().zip(&self.dy) {
            *d += e;
        }
        Ok(st)
    }

    /// H of f_vex at the iterate, and the Jacobi particles: where a diagonal of J's 2×2 block
    /// exceeds the preconditioner's by `JACOBI_FACTOR`, the block's inverse.
    fn jacobi_blocks(
        &mut self,
        scene: &TernaryScene,
        tau: f64,
        kappa: [f64; 2],
        md: [f64; 2],
        mm: [f64; 2],
    ) {
        let n = scene.len();
        let split = scene.free_energy.split();
        let (x, km, kmk, kd, kkd) = (&self.x, &self.km, &self.kmk, &self.kd, &self.kkd);
        let (hpp, rest) = self.h.split_at_mut(n);
        let (hpn, hnn) = rest.split_at_mut(n);
        // Particles in tasks as `in_tasks`; each is computed alone, so the result is the same.
        let task = if n < TASKS_FROM { n.max(1) } else { TASK };
        let block =
            |first: usize, (jacobi, jinv, h): (&mut [bool], &mut [f64], [&mut [f64]; 3])| {
                let [hpp, hpn, hnn] = h;
                for k in 0..jacobi.len() {
                    let i = first + k;
                    let hv = split.vex_hessian_at(&Composition::from_pn([x[i], x[n + i]]));
                    let h = [hv[0][0], hv[0][1], hv[1][1]];
                    (hpp[k], hpn[k], hnn[k]) = (h[0], h[1], h[2]);
                    // (K_M H)_ab + κ'_b (K_M K)_ab with K_M = [[PP, PN], [PN, NN]] row i's diagonals.
                    let kmat = [[km[i], km[n + i]], [km[n + i], km[2 * n + i]]];
                    let kkmat = [[kmk[i], kmk[n + i]], [kmk[n + i], kmk[2 * n + i]]];
                    let hm = [[h[0], h[1]], [h[1], h[2]]];
                    let mut j = [[0.0; 2]; 2];
                    for a in 0..2 {
                        for b in 0..2 {
                            j[a][b] = kmat[a][0] * hm[0][b]
                                + kmat[a][1] * hm[1][b]
                                + kappa[b] * kkmat[a][b];
                        }
                        j[a][a] += 1.0 / tau;
                    }
                    let pdiag = |a: usize| 1.0 / tau + md[a] * kd[i] + mm[a] * kappa[a] * kkd[i];
                    let stiff =
                        j[0][0] > JACOBI_FACTOR * pdiag(0) || j[1][1] > JACOBI_FACTOR * pdiag(1);
                    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                    jacobi[k] = stiff && det.is_finite() && det != 0.0;
                    if jacobi[k] {
                        let inv = [j[1][1] / det, -j[0][1] / det, -j[1][0] / det, j[0][0] / det];
                        jinv[4 * k..4 * k + 4].copy_from_slice(&inv);
                    }
                }
            };
        self.jacobi
            .par_chunks_mut(task)
            .zip(self.jinv.par_chunks_mut(4 * task))
            .zip(hpp.par_chunks_mut(task))
            .zip(hpn.par_chunks_mut(task))
            .zip(hnn.par_chunks_mut(task))
            .enumerate()
            .with_min_len(if self.parallel { 1 } else { usize::MAX })
            .for_each(|(t, ((((jacobi, jinv), hpp), hpn), hnn))| {
                block(t * task, (jacobi, jinv, [hpp, hpn, hnn]))
            });
    }

    /// From `x` along `delta` into `xt` (with its residual `rt`): whole when small (`big`), else
    /// the curved update in log-ratios with Armijo backtracking, else the straight step cut to
    /// the edges. Returns θ, or `None` when the residual did not fall.
    fn damped_update(
        &mut self,
        scene: &TernaryScene,
        params: (f64, [f64; 2]),
        (rnorm, big): (f64, f64),
        o: &NewtonOptions,
    ) -> Option<f64> {
        let n = scene.len();
        let v = &scene.volume[..];
        let residual_at_xt = |s: &mut Self| {
            Self::residual(
                scene,
                (&s.flux, s.parallel),
                params,
                &s.xt,
                &s.b,
                &s.g,
                &mut s.mu,
                &mut s.rt,
                (&mut s.t1, &mut s.t2),
            );
            wnorm(&s.v2, &s.rt)
        };
        if big <= o.straight {
            for i in 0..2 * n {
                self.xt[i] = self.x[i] + self.delta[i];
            }
            residual_at_xt(self);
            return Some(1.0);
        }
        // The curved update: y, Δy = (dφ/dy)⁻¹ δ capped, and both masses.
        let mut m0 = [0.0; 2];
        for i in 0..n {
            let c = Composition::from_pn([self.x[i], self.x[n + i]]);
            let y = c.log_ratios();
            // (dφ/dy)⁻¹ δ in closed form (no determinant to cancel near an edge):
            // Δy_a = δ_a/φ_a + (δ_P + δ_N)/φ_S.
            let (dp, dn) = (self.delta[i], self.delta[n + i]);
            let ds = (dp + dn) / c.s;
            let mut dy = [dp / c.p + ds, dn / c.n + ds];
            let largest = dy[0].abs().max(dy[1].abs());
            if largest > LOG_RATIO_STEP {
                dy = dy.map(|d| d * LOG_RATIO_STEP / largest);
            }
            self.y[i] = y[0];
            self.y[n + i] = y[1];
            self.dy[i] = dy[0];
            self.dy[n + i] = dy[1];
            m0[0] += v[i] * c.p;
            m0[1] += v[i] * c.n;
        }
        let curved = backtrack(1.0, 30, |theta| {
            self.along_curve(v, theta, m0);
            let rn = residual_at_xt(self);
            let accepted = rn <= (1.0 - 1e-4 * theta) * rnorm;
            if accepted && o.settle {
                self.settle_dilute(scene, params, rn, o.straight);
            }
            accepted
        });
        if curved.is_some() {
            return curved;
        }
        // The straight step cut to 0.99 of the distance to the edges.
        let mut theta: f64 = 1.0;
        for i in 0..n {
            let (xp, xn) = (self.x[i], self.x[n + i]);
            let (dp, dn) = (self.delta[i], self.delta[n + i]);
            for (x, d) in [(xp, dp), (xn, dn), (1.0 - xp - xn, -dp - dn)] {
                if d < 0.0 {
                    theta = theta.min(TO_BOUNDARY * x / -d);
                }
            }
        }
        backtrack(theta, 40, |theta| {
            for i in 0..2 * n {
                self.xt[i] = self.x[i] + theta * self.delta[i];
            }
            residual_at_xt(self) <= (1.0 - 1e-4 * theta) * rnorm
        })
    }

    /// Where the update moved a fraction by more than `straight` of itself, Newton's linear model
    /// is poor: a dilute particle whose right-hand side the noise pushed over an edge creeps
    /// towards its solution by about a factor e per iteration (its log barrier against the
    /// linear terms). There each particle's own equation, its neighbours held, is solved
    /// (`LocalEquation`), the masses are restored in proportion to φ_a φ_S, and `xt`, `rt`
    /// keep the result if the residual's norm did not rise above `rn`.
    fn settle_dilute(
        &mut self,
        scene: &TernaryScene,
        (tau, kappa): (f64, [f64; 2]),
        rn: f64,
        straight: f64,
    ) {
        let n = scene.len();
        let v = &scene.volume[..];
        let split = scene.free_energy.split();
        let (x, delta, xt, rt, km, kmk) = (
            &self.x,
            &self.delta,
            &self.xt,
            &self.rt,
            &self.km,
            &self.kmk,
        );
        in_tasks(
            self.parallel,
            &mut self.t3,
            &mut self.settled,
            |first, tp, tn| {
                let mut moved = false;
                for (k, (tp, tn)) in tp.iter_mut().zip(tn).enumerate() {
                    let i = first + k;
                    let (xp, xn) = (x[i], x[n + i]);
                    let (dp, dn) = (delta[i], delta[n + i]);
                    let far = [(xp, dp), (xn, dn), (1.0 - xp - xn, -dp - dn)]
                        .iter()
                        .any(|&(x, d)| d.abs() > straight * x * (1.0 - x));
                    (*tp, *tn) = (0.0, 0.0);
                    if !far {
                        continue;
                    }
                    let at = |k: &[f64]| [[k[i], k[n + i]], [k[n + i], k[2 * n + i]]];
                    let local = LocalEquation {
                        x: Composition::from_pn([xt[i], xt[n + i]]),
                        r: [rt[i], rt[n + i]],
                        km: at(km),
                        kmk: at(kmk),
                        tau,
                        kappa,
                    };
                    if let Some(c) = local.solve(&split) {
                        (*tp, *tn) = (c.p - xt[i], c.n - xt[n + i]);
                        moved = true;
                    }
                }
                moved
            },
        );
        if !self.settled.iter().any(|&m| m) {
            return;
        }
        project_mass(v, &self.xt, &mut self.t3);
        for i in 0..2 * n {
            self.sr[i] = self.xt[i];
            self.xt[i] += self.t3[i];
        }
        std::mem::swap(&mut self.rt, &mut self.rhs);
        Self::residual(
            scene,
            (&self.flux, self.parallel),
            (tau, kappa),
            &self.xt,
            &self.b,
            &self.g,
            &mut self.mu,
            &mut self.rt,
            (&mut self.t1, &mut self.t2),
        );
        let settled = wnorm(&self.v2, &self.rt);
        if !(settled <= rn && inside_simplex(&self.xt)) {
            std::mem::swap(&mut self.xt, &mut self.sr);
            std::mem::swap(&mut self.rt, &mut self.rhs);
        }
    }

    /// `xt` = σ(y + θΔy + λ) with λ ∈ R² such that both masses are `m0` (Newton on λ).
    fn along_curve(&mut self, v: &[f64], theta: f64, m0: [f64; 2]) {
        let n = v.len();
        let (y, dy, par) = (&self.y, &self.dy, self.parallel);
        // xt at λ from particle `first` on, and those particles' masses and the masses'
        // derivatives in λ: [m_P, m_N, ∂m_P/∂λ_P, ∂m_P/∂λ_N, ∂m_N/∂λ_P, ∂m_N/∂λ_N].
        let pass = |lam: [f64; 2]| {
            move |first: usize, xt_p: &mut [f64], xt_n: &mut [f64]| {
                let mut sums = [0.0; 6];
                for (k, (xt_p, xt_n)) in xt_p.iter_mut().zip(xt_n).enumerate() {
                    let i = first + k;
                    let c = Composition::from_log_ratios([
                        y[i] + theta * dy[i] + lam[0],
                        y[n + i] + theta * dy[n + i] + lam[1],
                    ]);
                    (*xt_p, *xt_n) = (c.p, c.n);
                    let j = c.jacobian_of_log_ratios();
                    let terms = [c.p, c.n, j[0][0], j[0][1], j[1][0], j[1][1]];
                    for (sum, term) in sums.iter_mut().zip(terms) {
                        *sum += v[i] * term;
                    }
                }
                sums
            }
        };
        let mut lam = [0.0; 2];
        for _ in 0..50 {
            in_tasks(par, &mut self.xt, &mut self.partial, pass(lam));
            let s = self.partial.iter().fold([0.0; 6], |mut s, p| {
                s.iter_mut().zip(p).for_each(|(s, p)| *s += p);
                s
            });
            let (m, dm) = ([s[0], s[1]], [[s[2], s[3]], [s[4], s[5]]]);
            let (e0, e1) = (m0[0] - m[0], m0[1] - m[1]);
            let det = dm[0][0] * dm[1][1] - dm[0][1] * dm[1][0];
            let step = [
                (dm[1][1] * e0 - dm[0][1] * e1) / det,
                (-dm[1][0] * e0 + dm[0][0] * e1) / det,
            ];
            if !(step[0].is_finite() && step[1].is_finite()) {
                // A singular mass Jacobian: this point fails the line search's residual test.
                break;
            }
            lam[0] += step[0];
            lam[1] += step[1];
            if step[0].abs().max(step[1].abs()) <= 1e-15 * (1.0 + lam[0].abs().max(lam[1].abs())) {
                break;
            }
        }
        in_tasks(par, &mut self.xt, &mut self.partial, pass(lam));
    }
}

/// Particles per task of `in_tasks`: fixed, so that sums over tasks do not depend on the threads.
const TASK: usize = 4096;
/// Scenes with fewer particles take one pass: a pass over 10⁴ particles takes microseconds,
/// too little to hand to the thread pool. The choice depends on the scene, never on the threads.
const TASKS_FROM: usize = 1 << 15;

/// `pass(first, a, b)` over a 2N vector's halves a and b from particle `first` on, each pass's
/// result in `results`, in order. On a large scene the passes are tasks of `TASK` particles, in
/// parallel when `par`: so a sum over `results` is the same with and without `par`. On a small
/// scene it is one pass over all particles, the plain loop.
fn in_tasks<T: Send>(
    par: bool,
    out: &mut [f64],
    results: &mut Vec<T>,
    pass: impl Fn(usize, &mut [f64], &mut [f64]) -> T + Sync,
) {
    let n = out.len() / 2;
    let (a, b) = out.split_at_mut(n);
    if n < TASKS_FROM {
        results.clear();
        results.push(pass(0, a, b));
        return;
    }
    a.par_chunks_mut(TASK)
        .zip(b.par_chunks_mut(TASK))
        .enumerate()
        .with_min_len(if par { 1 } else { usize::MAX })
        .map(|(k, (a, b))| pass(k * TASK, a, b))
        .collect_into_vec(results);
}

/// One particle's residual as a function of its own composition c, its neighbours held:
/// r + (c − x)/τ + K_M (f_vex'(c) − f_vex'(x)) + (K_M K)(κ ∘ (c − x)), with K_M, K_M K the
/// particle's 2×2 diagonals of −L_M and L_M L (`jacobi_blocks`' J is its derivative).
struct LocalEquation {
    x: Composition,
    r: [f64; 2],
    km: [[f64; 2]; 2],
    kmk: [[f64; 2]; 2],
    tau: f64,
    kappa: [f64; 2],
}

impl LocalEquation {
    fn at(&self, split: &Split, c: &Composition, f0: [f64; 2]) -> [f64; 2] {
        let f = split.vex_mu_at(c);
        let d = [c.p - self.x.p, c.n - self.x.n];
        [0, 1].map(|a| {
            self.r[a]
                + d[a] / self.tau
                + (0..2)
                    .map(|b| self.km[a][b] * (f[b] - f0[b]) + self.kmk[a][b] * self.kappa[b] * d[b])
                    .sum::<f64>()
        })
    }

    /// Its root by Newton in the log-ratios with backtracking (inside the simplex by
    /// construction), to a residual of 1e-10 of the start's; None when that fails.
    fn solve(&self, split: &Split) -> Option<Composition> {
        let f0 = split.vex_mu_at(&self.x);
        let norm = |g: [f64; 2]| g[0].hypot(g[1]);
        let (mut c, mut g) = (self.x, self.r);
        let goal = 1e-10 * norm(self.r);
        for _ in 0..30 {
            if norm(g) <= goal {
                return Some(c);
            }
            let h = split.vex_hessian_at(&c);
            let dphi = c.jacobian_of_log_ratios();
            // dG/dy = (I/τ + K_M H + K_M K κ) dφ/dy.
            let mut j = [[0.0; 2]; 2];
            for a in 0..2 {
                for b in 0..2 {
                    let dgdphi = |k: usize| {
                        let id = if a == k { 1.0 / self.tau } else { 0.0 };
                        id + self.km[a][0] * h[0][k]
                            + self.km[a][1] * h[1][k]
                            + self.kmk[a][k] * self.kappa[k]
                    };
                    j[a][b] = dgdphi(0) * dphi[0][b] + dgdphi(1) * dphi[1][b];
                }
            }
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            let mut eta = [
                -(j[1][1] * g[0] - j[0][1] * g[1]) / det,
                -(-j[1][0] * g[0] + j[0][0] * g[1]) / det,
            ];
            if !(eta[0].is_finite() && eta[1].is_finite()) {
                return None;
            }
            let largest = eta[0].abs().max(eta[1].abs());
            if largest > LOG_RATIO_STEP {
                eta = eta.map(|e| e * LOG_RATIO_STEP / largest);
            }
            let y = c.log_ratios();
            let mut t = 1.0;
            loop {
                let cn = Composition::from_log_ratios([y[0] + t * eta[0], y[1] + t * eta[1]]);
                let gn = self.at(split, &cn, f0);
                if norm(gn) < (1.0 - 1e-4 * t) * norm(g) {
                    (c, g) = (cn, gn);
                    break;
                }
                t *= 0.5;
                if t < 1e-6 {
                    return None;
                }
            }
        }
        (norm(g) <= 1e-3 * norm(self.r)).then_some(c)
    }
}

/// One step's equation at the current iterate `w.x`, with its residual `w.r`.
struct Problem<'s, 'w, 'a> {
    scene: &'s TernaryScene,
    solvers: &'s mut [Box<dyn LinearSolver + 'a>; 2],
    w: &'w mut TernaryNewton<'a>,
    tau: f64,
    kappa: [f64; 2],
    /// The preconditioner's per-field constants, and whether it couples the fields.
    md: [f64; 2],
    mm: [f64; 2],
    coupled: bool,
    /// ‖r‖ at the iterate.
    rnorm: f64,
    options: &'s NewtonOptions,
}

impl Problem<'_, '_, '_> {
    /// The residual at `x` into `r`.
    fn residual_at_x(&mut self) {
        let w = &mut *self.w;
        TernaryNewton::residual(
            self.scene,
            (&w.flux, w.parallel),
            (self.tau, self.kappa),
            &w.x,
            &w.b,
            &w.g,
            &mut w.mu,
            &mut w.r,
            (&mut w.t1, &mut w.t2),
        );
    }
}

impl NewtonProblem for Problem<'_, '_, '_> {
    const TEST: Test = Test::Proposed;
    const DOMAIN: &'static str = "the simplex";

    /// H of f_vex, the Jacobi blocks and −r.
    fn linearise(&mut self) -> Result<(), NewtonError> {
        let (scene, w) = (self.scene, &mut *self.w);
        w.jacobi_blocks(scene, self.tau, self.kappa, self.md, self.mm);
        let (n, r) = (scene.len(), &w.r);
        in_tasks(w.parallel, &mut w.rhs, &mut Vec::new(), |first, a, b| {
            for (first, out) in [(first, a), (n + first, b)] {
                let len = out.len();
                out.iter_mut()
                    .zip(&r[first..first + len])
                    .for_each(|(o, r)| *o = -r);
            }
        });
        self.rnorm = wnorm(&w.v2, &w.r);
        Ok(())
    }

    fn solve(&mut self, forcing: f64, max: usize) -> Result<Krylov, NewtonError> {
        let system = (self.tau, self.kappa, self.coupled);
        let lap = &self.scene.laplacian;
        let st = self
            .w
            .krylov(lap, self.solvers, system, (forcing, max), None)?;
        // Σ V δ_a = 0 for each field, restored in proportion to φ_a φ_S (round-off sized).
        project_mass(&self.scene.volume, &self.w.x, &mut self.w.delta);
        Ok(Krylov {
            iterations: st.iterations,
            relative: st.relative,
        })
    }

    /// δ += e with J e = rhs − J δ, GMRES restarted on what the loose solve left.
    fn refine(&mut self, forcing: f64, max: usize) -> Result<Krylov, NewtonError> {
        let system = (self.tau, self.kappa, self.coupled);
        let lap = &self.scene.laplacian;
        let rnorm = Some(self.rnorm);
        let st = self
            .w
            .krylov(lap, self.solvers, system, (forcing, max), rnorm)?;
        project_mass(&self.scene.volume, &self.w.x, &mut self.w.delta);
        Ok(Krylov {
            iterations: st.iterations,
            relative: st.relative,
        })
    }

    fn size(&mut self) -> Size {
        let w = &mut *self.w;
        let [err, big] = update_size(w.parallel, &w.x, &mut w.delta, &mut w.sizes);
        Size { err, big }
    }

    fn take_whole(&mut self) {
        add(&mut self.w.x, &self.w.delta);
    }

    fn damp(&mut self, size: Size) -> Result<Option<Taken>, NewtonError> {
        let params = (self.tau, self.kappa);
        let w = &mut *self.w;
        let Some(theta) = w.damped_update(self.scene, params, (self.rnorm, size.big), self.options)
        else {
            return Ok(None);
        };
        let (n, x) = (self.scene.len(), &w.x);
        in_tasks(w.parallel, &mut w.xt, &mut w.sizes, |first, a, b| {
            let mut applied: f64 = 0.0;
            for (first, xt) in [(first, a), (n + first, b)] {
                for (xt, x) in xt.iter().zip(&x[first..]) {
                    applied = applied.max((xt - x).abs());
                }
            }
            [applied, 0.0]
        });
        let applied = w.sizes.iter().fold(0.0f64, |a, b| a.max(b[0]));
        std::mem::swap(&mut w.x, &mut w.xt);
        std::mem::swap(&mut w.r, &mut w.rt);
        Ok(Some(Taken {
            theta,
            applied,
            err: size.err,
            residual: Some((self.rnorm, wnorm(&w.v2, &w.r))),
        }))
    }

    fn inside(&self) -> bool {
        inside_simplex(&self.w.x)
    }
}

/// The update's size in the convergence measure, max |δ_k| / (φ_k (1 − φ_k)) over the three
/// fractions with changes within four ulps counted as zero (err), and without that allowance
/// (big: whether the whole step is safe).
fn update_size(par: bool, x: &[f64], delta: &mut [f64], sizes: &mut Vec<[f64; 2]>) -> [f64; 2] {
    let n = x.len() / 2;
    // `in_tasks` hands out δ's chunks; they are only read.
    in_tasks(par, delta, sizes, |first, dp, dn| {
        let (mut err, mut big): (f64, f64) = (0.0, 0.0);
        for (k, (&dp, &dn)) in dp.iter().zip(dn.iter()).enumerate() {
            let (xp, xn) = (x[first + k], x[n + first + k]);
            // φ_S = 1 − φ_P − φ_N carries an absolute error of an ulp of 1, not of φ_S.
            let xs = 1.0 - xp - xn;
            for (x, d, ulps) in [(xp, dp, xp), (xn, dn, xn), (xs, -dp - dn, 1.0 - xs)] {
                let sx = x * (1.0 - x);
                err = err.max((d.abs() - 4.0 * f64::EPSILON * ulps).max(0.0) / sx);
                big = big.max(d.abs() / sx);
            }
        }
        [err, big]
    });
    sizes
        .iter()
        .fold([0.0f64; 2], |a, b| [a[0].max(b[0]), a[1].max(b[1])])
}

/// Newton's start for a noisy step: b = φⁿ + ξ where it keeps every fraction at least half of
/// φⁿ's, φⁿ where not (the 3σ tail of a dilute fraction), with both masses restored to φⁿ's in
/// proportion to φ_a φ_S. Away from interfaces the step's solution is close to b (the implicit
/// part damps the noise's fine scales little at these mobilities), so Newton starts near it.
fn noisy_start(v: &[f64], phi: &[f64], b: &[f64], x: &mut [f64]) {
    let n = v.len();
    for i in 0..n {
        let now = Composition::from_pn([phi[i], phi[n + i]]);
        let keep = half_inside(&Composition::from_pn([b[i], b[n + i]]), &now);
        for j in [i, n + i] {
            x[j] = if keep { b[j] } else { phi[j] };
        }
    }
    for a in 0..2 {
        let (mut missing, mut weight) = (0.0, 0.0);
        for i in 0..n {
            let s = 1.0 - x[i] - x[n + i];
            missing += v[i] * (phi[a * n + i] - x[a * n + i]);
            weight += v[i] * x[a * n + i] * s;
        }
        for i in 0..n {
            let s = 1.0 - x[i] - x[n + i];
            x[a * n + i] += missing / weight * x[a * n + i] * s;
        }
    }
}

/// Every fraction of `ex` at least half of that of `now` (so M stays positive definite there).
fn half_inside(ex: &Composition, now: &Composition) -> bool {
    ex.p >= 0.5 * now.p && ex.n >= 0.5 * now.n && ex.s >= 0.5 * now.s
}

/// φ_P > 0, φ_N > 0, φ_S > 0 at every particle of a 2N vector.
pub(crate) fn inside_simplex(x: &[f64]) -> bool {
    let n = x.len() / 2;
    (0..n)
        .into_par_iter()
        .with_min_len(TASKS_FROM)
        .all(|i| x[i] > 0.0 && x[n + i] > 0.0 && 1.0 - x[i] - x[n + i] > 0.0)
}

/// Make Σ V δ_a = 0 for each field, in proportion to φ_a φ_S: a uniform shift of round-off size
/// would be a large relative change where a fraction is near 0.
fn project_mass(v: &[f64], x: &[f64], delta: &mut [f64]) {
    let n = v.len();
    for a in 0..2 {
        let (mut m, mut w) = (0.0, 0.0);
        for i in 0..n {
            let s = 1.0 - x[i] - x[n + i];
            m += v[i] * delta[a * n + i];
            w += v[i] * x[a * n + i] * s;
        }
        for i in 0..n {
            let s = 1.0 - x[i] - x[n + i];
            delta[a * n + i] -= m / w * x[a * n + i] * s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{noisy_start, LocalEquation, StepParams, StepStart, TernaryNewton};
    use crate::config::ThermalNoiseConfig;
    use crate::integrate::newton::{NewtonOptions, SolveCost};
    use crate::integrate::thermal_noise::ThermalNoise;
    use crate::model::Composition;
    use crate::scene::TernaryScene;

    /// One step of order 1 of `dt` from `start` at Newton tolerance `tol`: the fields and the
    /// Newton iterations.
    fn solve_one(scene: &TernaryScene, start: StepStart, tol: f64, dt: f64) -> (Vec<f64>, u64) {
        let (out, cost) = solve_with(scene, start, tol, dt, (true, true));
        (out, cost.newton)
    }

    /// `solve_one` with its cost, with the dilute particles settled or not, and the local
    /// regime's updates solved loosely first or not.
    fn solve_with(
        scene: &TernaryScene,
        start: StepStart,
        tol: f64,
        dt: f64,
        (settle, loose_last): (bool, bool),
    ) -> (Vec<f64>, SolveCost) {
        let defaults = NewtonOptions::for_ternary(tol, 2000);
        let params = StepParams {
            order: 1,
            newton: NewtonOptions {
                settle,
                last_forcing: defaults.last_forcing.filter(|_| loose_last),
                ..defaults
            },
            dd: 0.0,
            m_ref: 1.0,
            total_volume: scene.volume.iter().sum(),
        };
        let mut newton = TernaryNewton::new(scene);
        let solver = || crate::linsolve::for_scene(scene, &scene.config.solver).unwrap();
        let mut solvers = [solver(), solver()];
        let mut out = vec![0.0; 2 * scene.len()];
        let cost = newton
            .solve_step(scene, &mut solvers, &params, start, dt, &mut out)
            .unwrap();
        (out, cost)
    }

    /// An order-1 step from φ with the noise's increment ξ.
    fn noisy_step<'h>(phi: &'h [f64], xi: &'h [f64]) -> StepStart<'h> {
        StepStart {
            phi,
            prev: None,
            guess: None,
            noise: Some(xi),
        }
    }

    /// The largest difference of the three fractions of x from those of `reference` (2N), in
    /// Newton's convergence measure (over φ (1 − φ) of the reference).
    fn distance(x: &[f64], reference: &[f64]) -> f64 {
        let n = x.len() / 2;
        let mut worst: f64 = 0.0;
        for i in 0..n {
            let (a, b) = ([x[i], x[n + i]], [reference[i], reference[n + i]]);
            let (sa, sb) = (1.0 - a[0] - a[1], 1.0 - b[0] - b[1]);
            for (x, y) in [(a[0], b[0]), (a[1], b[1]), (sa, sb)] {
                worst = worst.max((x - y).abs() / (y * (1.0 - y)));
            }
        }
        worst
    }

    /// Two solutions of a step at Newton tolerance 1e-10 agree to 1e-9 of each φ_a's distance to
    /// the nearer edge.
    fn assert_same_step(x: &[f64], y: &[f64]) {
        for (j, (&a, &c)) in x.iter().zip(y).enumerate() {
            assert!((a - c).abs() <= 1e-9 * a.min(1.0 - a), "entry {j}: {a} {c}");
        }
    }

    /// A small NIPS film (32 × 40, the dope (0.2, 0.25) under the bath) and one step's capped
    /// noise at Δt = 16, which pushes some dilute bath particles' b below half of φⁿ: φⁿ and ξ.
    fn noisy_film() -> (TernaryScene, Vec<f64>, Vec<f64>) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/nips.toml");
        let sets = [
            "domain.particles=[32,40]",
            "initial.layers=[{ y_max = 14.0, phi = [0.2, 0.25] }, { phi = [0.006, 0.98] }]",
            "time.dt=16.0",
        ]
        .map(String::from);
        let cfg = crate::config::load(Some(&path), &sets).unwrap().scene;
        let scene = TernaryScene::build(cfg).unwrap();
        let phi = scene.initial_field().unwrap();
        let mut xi = vec![0.0; 2 * scene.len()];
        let noise = ThermalNoiseConfig {
            strength: 1e-4,
            seed: 3,
            cap: 3.0,
        };
        ThermalNoise::new(&scene, noise).draw(&scene, &phi, 0, 16.0, &mut xi);
        (scene, phi, xi)
    }

    /// On a scene large enough for tasks, the passes of `in_tasks` give bitwise the same results
    /// in parallel and not, and visit every particle once; a small scene takes one pass.
    #[test]
    fn task_results_do_not_depend_on_the_threads() {
        let n = super::TASKS_FROM + 5 * super::TASK + 123;
        let v: Vec<f64> = (0..n)
            .map(|i| 1.0 + ((i * 7919) % 1013) as f64 / 1013.0)
            .collect();
        let run = |par: bool, n: usize| {
            let (mut out, mut sums) = (vec![1.0; 2 * n], Vec::new());
            super::in_tasks(par, &mut out, &mut sums, |first, a, b| {
                let mut s = [0.0; 2];
                for (k, (a, b)) in a.iter_mut().zip(b).enumerate() {
                    let w = v[first + k];
                    (*a, *b) = (*a + w, *b - w);
                    s[0] += w;
                    s[1] += w.sin();
                }
                s
            });
            (sums, out)
        };
        let ((serial, a), (parallel, b)) = (run(false, n), run(true, n));
        assert_eq!(serial.len(), n.div_ceil(super::TASK));
        let bits = |s: &[[f64; 2]]| s.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&serial), bits(&parallel));
        assert_eq!(a, b);
        let total: f64 = v.iter().sum();
        let summed: f64 = serial.iter().map(|s| s[0]).sum();
        assert!((summed - total).abs() < 1e-9 * total);
        assert!((0..n).all(|i| a[i] == 1.0 + v[i] && a[n + i] == 1.0 - v[i]));
        assert_eq!(run(true, 1000).0.len(), 1);
    }

    /// The noisy start changes where Newton begins, not where it ends: a noisy step of a small
    /// NIPS film (capped noise at Δt = 16, so that some dilute particles' b falls below half of
    /// φⁿ) gives the step from φⁿ to Newton's tolerance. The start keeps both masses, takes b where b keeps
    /// every fraction at least half of φⁿ's, and φⁿ where not.
    #[test]
    fn noisy_start_keeps_the_masses_and_the_step() {
        let (scene, phi, xi) = noisy_film();
        let (n, v) = (scene.len(), &scene.volume[..]);
        let b: Vec<f64> = phi.iter().zip(&xi).map(|(p, x)| p + x).collect();
        // Whether b keeps each fraction (P, N, S) of particle i at least half of φⁿ's.
        let keeps = |i: usize| {
            let s = |f: &[f64]| 1.0 - f[i] - f[n + i];
            b[i] >= 0.5 * phi[i] && b[n + i] >= 0.5 * phi[n + i] && s(&b) >= 0.5 * s(&phi)
        };
        let outside = (0..n).filter(|&i| !keeps(i)).count();
        assert!(outside > 0, "the test needs dilute particles that b leaves");

        let mut x0 = vec![0.0; 2 * n];
        noisy_start(v, &phi, &b, &mut x0);
        for a in 0..2 {
            let mass = |f: &[f64]| (0..n).map(|i| v[i] * f[a * n + i]).sum::<f64>();
            assert!((mass(&x0) - mass(&phi)).abs() <= 1e-14 * mass(&phi));
        }
        for i in 0..n {
            let from = if keeps(i) { &b } else { &phi };
            for j in [i, n + i] {
                assert!((x0[j] - from[j]).abs() <= 1e-2 * from[j], "particle {i}");
            }
        }

        let step = |guess: Option<&[f64]>| {
            let start = StepStart {
                phi: &phi,
                prev: None,
                guess,
                noise: Some(&xi),
            };
            solve_one(&scene, start, 1e-10, 16.0).0
        };
        assert_same_step(&step(None), &step(Some(&phi)));
    }

    /// Newton ends once the error it leaves is within `newton_tol`, not one confirming iteration
    /// later, and not before: a step of `configs/ternary-periodic.toml` (40 × 40) from its noisy
    /// start at tolerance 1e-8 agrees with the step at 1e-14 to 1e-8 in the convergence measure
    /// (1.6e-10 after updates 3.9e-3 and 2.7e-6; stopping one iteration earlier leaves 2.7e-6),
    /// in 2 iterations against 3.
    #[test]
    fn newton_stops_when_the_error_left_is_within_tolerance() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ternary-periodic.toml");
        let sets = ["domain.particles=[40,40]".to_string()];
        let cfg = crate::config::load(Some(&path), &sets).unwrap().scene;
        let scene = TernaryScene::build(cfg).unwrap();
        let phi = scene.initial_field().unwrap();
        let step = |tol: f64| {
            let start = StepStart {
                phi: &phi,
                prev: None,
                guess: None,
                noise: None,
            };
            solve_one(&scene, start, tol, 20.0)
        };
        let ((loose, k_loose), (tight, k_tight)) = (step(1e-8), step(1e-14));
        assert!(
            k_loose >= 2 && k_loose < k_tight,
            "{k_loose} and {k_tight} iterations"
        );
        let worst = distance(&loose, &tight);
        assert!(
            worst <= 1e-8,
            "the step at 1e-8 is {worst:e} from the converged one"
        );
    }

    /// Far from the solution the contraction of two updates says nothing of the next. The noisy
    /// film's first step has updates 6.7, 2.8, 1.27, 1.0e-2, 2.4e-4, 3.9e-6, …: trusting the
    /// ratio 0.008 after 1.27 would stop at 1e-4 with 2.4e-4 left. At each loose tolerance the
    /// step is within it of the converged step, in fewer iterations.
    #[test]
    fn early_contraction_does_not_stop_newton() {
        let (scene, phi, xi) = noisy_film();
        let start = noisy_step(&phi, &xi);
        let (tight, k_tight) = solve_one(&scene, start, 1e-12, 16.0);
        for tol in [1e-4, 1e-3] {
            let (loose, k) = solve_one(&scene, start, tol, 16.0);
            let worst = distance(&loose, &tight);
            assert!(
                worst <= tol && k < k_tight,
                "tol {tol:e}: {k} iterations (against {k_tight}), {worst:e} from the converged step"
            );
        }
    }

    /// Settling the dilute particles changes the path, not the end: the noisy film's step with
    /// them settled equals the step without to Newton's tolerance (1e-10), in fewer iterations
    /// (8 against 10 on this step).
    #[test]
    fn settled_dilute_particles_reach_the_same_step_sooner() {
        let (scene, phi, xi) = noisy_film();
        let step = |settle: bool| {
            let start = noisy_step(&phi, &xi);
            let (out, cost) = solve_with(&scene, start, 1e-10, 16.0, (settle, true));
            (out, cost.newton)
        };
        let ((settled, k_settled), (plain, k_plain)) = (step(true), step(false));
        assert!(
            k_settled < k_plain,
            "{k_settled} iterations settled, {k_plain} not"
        );
        assert_same_step(&settled, &plain);
    }

    /// The noisy film's first step at 1e-3: its last update, solved only to `NewtonOptions::last_forcing`,
    /// leaves the step within 1e-3 of the converged one, in fewer GMRES iterations than solving
    /// it to the usual forcing.
    #[test]
    fn a_loosely_solved_last_update_is_within_tolerance() {
        let (scene, phi, xi) = noisy_film();
        let start = noisy_step(&phi, &xi);
        let (tight, _) = solve_one(&scene, start, 1e-12, 16.0);
        let ((loose, c_loose), (plain, c_plain)) = (
            solve_with(&scene, start, 1e-3, 16.0, (true, true)),
            solve_with(&scene, start, 1e-3, 16.0, (true, false)),
        );
        assert!(
            c_loose.krylov < c_plain.krylov,
            "{} GMRES iterations loose, {} not",
            c_loose.krylov,
            c_plain.krylov
        );
        for (x, name) in [(&loose, "loose"), (&plain, "plain")] {
            let worst = distance(x, &tight);
            assert!(
                worst <= 1e-3,
                "the {name} step is {worst:e} from the converged one"
            );
        }
    }

    /// `LocalEquation` is one particle's residual with its neighbours held, exactly: moving one
    /// particle's composition far (the log-ratios by (0.7, −0.4)) changes the whole residual
    /// there as the local equation says, to round-off, at a dilute bath particle and in the film.
    #[test]
    fn local_equation_is_one_particles_residual() {
        let (scene, phi, xi) = noisy_film();
        let n = scene.len();
        let params = StepParams {
            order: 1,
            newton: NewtonOptions::for_ternary(1e-8, 2000),
            dd: 0.0,
            m_ref: 1.0,
            total_volume: scene.volume.iter().sum(),
        };
        let mut newton = TernaryNewton::new(&scene);
        let solver = || crate::linsolve::for_scene(&scene, &scene.config.solver).unwrap();
        let mut solvers = [solver(), solver()];
        let mut out = vec![0.0; 2 * n];
        let start = noisy_step(&phi, &xi);
        // The step leaves the mobility, b and g of its equation in the solver.
        newton
            .solve_step(&scene, &mut solvers, &params, start, 16.0, &mut out)
            .unwrap();
        let (tau, kappa) = (16.0, scene.kappa);
        let residual_at = |x: &[f64]| {
            let (mut mu, mut r) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
            let (mut t1, mut t2) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
            TernaryNewton::residual(
                &scene,
                (&newton.flux, false),
                (tau, kappa),
                x,
                &newton.b,
                &newton.g,
                &mut mu,
                &mut r,
                (&mut t1, &mut t2),
            );
            r
        };
        let r0 = residual_at(&out);
        let split = scene.free_energy.split();
        // A bath particle (the top row) and a film particle (the bottom row).
        for i in [n - 5, 5] {
            let x = Composition::from_pn([out[i], out[n + i]]);
            let y = x.log_ratios();
            let c = Composition::from_log_ratios([y[0] + 0.7, y[1] - 0.4]);
            let mut moved = out.clone();
            (moved[i], moved[n + i]) = (c.p, c.n);
            let r1 = residual_at(&moved);
            let at = |k: &[f64]| [[k[i], k[n + i]], [k[n + i], k[2 * n + i]]];
            let local = LocalEquation {
                x,
                r: [r0[i], r0[n + i]],
                km: at(&newton.km),
                kmk: at(&newton.kmk),
                tau,
                kappa,
            };
            let predicted = local.at(&split, &c, split.vex_mu_at(&x));
            for (a, j) in [(0, i), (1, n + i)] {
                let (full, model) = (r1[j] - r0[j], predicted[a] - r0[j]);
                assert!(
                    (full - model).abs() <= 1e-9 * full.abs().max(model.abs()),
                    "particle {i}, field {a}: the residual moved by {full:e}, the local equation says {model:e}"
                );
            }
        }
    }
}
