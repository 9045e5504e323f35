//! The binary convex-splitting step under a constant mobility, in the H⁻¹ form.
//!
//! The step `c − b = −τ K μ(c)` (K = −L, τ = Δt M/γ₀, see `integrate::convex_splitting`) is the
//! Euler–Lagrange equation of the strictly convex functional
//!
//! ```text
//! Φ(c) = ‖c − b‖²_{H⁻¹}/(2τ) + Σ V [f_vex(c) + g c] + (κ'/2) ⟨c, K c⟩
//! ```
//!
//! on the set of cⁿ's mass, with g the explicit part and κ' = κ + A Δt M. Newton's direction
//! comes from CG on `(K⁺/τ + P (D + κ' K) P) δ = −(e/τ + P μ)`, e = K⁺(x − b), symmetric positive
//! definite on mean-free vectors (`linsolve::pcg`), preconditioned by the constant-coefficient
//! operator (D → d̄) that the FFT, Fourier-banded and direct solvers invert.
//!
//! **Jacobi rows** (where the solver has K⁺, the FFT). When f_vex'' spans decades (in a deep
//! quench from 0.2 in the interfaces to 10⁸ in the bulk), rows where f_vex'' dominates the
//! operator's off-diagonal part K⁺/τ + κ'K get 1/(D_i + ν), the others the constant-coefficient
//! solve of their part of the residual: positive definite for any choice of rows, so CG stays CG.
//!
//! **The damped update.** With K⁺: along the curve `c_i(θ) = σ(s_i + θ Δs_i + λ(θ))` in logit
//! space, whose tangent at θ = 0 is δ (Δs_i = δ_i/(c_i(1−c_i)), capped), λ restoring the mass:
//! every c stays inside (0, 1), and a particle whose Newton model overshoots far below 0 does not
//! cut everybody's step; Armijo backtracking on Φ. Without K⁺ (Fourier-banded, direct), the
//! straight step cut at 0.99 of the distance to 0 or 1 and a line search on Φ'. The convergence
//! test measures the update taken (`Test::Taken`).
//!
//! The H⁻¹ term needs K⁺(x − b): Newton starts from the extrapolation of the history, so it
//! needs K⁺(cⁿ − cⁿ⁻¹), the converged K⁺(c − cⁿ) the previous step carried along (CG carries
//! K⁺ of its iterates), kept in the stepper's state as `d`.

use super::{
    add, backtrack, binary_start, ladder, restore_mass, sigmoid, Bdf, Krylov, NewtonError,
    NewtonOptions, NewtonProblem, Size, SolveCost, Taken, Test, LOGIT_STEP, TO_BOUNDARY,
};
use crate::linsolve::pcg::{project, HmOneCg, HmOneSystem};
use crate::linsolve::LinearSolver;
use crate::scene::Scene;
use std::f64::consts::PI;

/// f_vex'' max/min ratio at cⁿ above which the preconditioner has Jacobi rows (with K⁺).
const JACOBI_SPREAD: f64 = 1e3;
/// Jacobi rows: f_vex'' above this fraction of 1/(τ λ_min) (and above κ λ_max).
const JACOBI_FRACTION: f64 = 0.03;

/// A state a step starts from, and what the step needs of its history.
#[derive(Clone, Copy)]
pub(crate) struct History<'h> {
    pub c: &'h [f64],
    /// c one level back, and the step from it to `c`.
    pub prev: Option<(&'h [f64], f64)>,
    /// K⁺(c − prev), when `prev` is set.
    pub d: &'h [f64],
    /// A better start for Newton than extrapolating the history (inside (0, 1), of c's mass).
    pub guess: Option<&'h [f64]>,
}

/// The step's constants.
pub(crate) struct StepParams {
    pub order: u8,
    pub newton: NewtonOptions,
    /// Douglas–Dupont A (order 2).
    pub dd: f64,
    pub total_volume: f64,
}

/// The H⁻¹ Newton solver's work vectors, allocated once.
pub(crate) struct Hm1Newton {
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
    /// Whether the solver applies K⁺ exactly (curved update and Jacobi rows).
    has_pinv: bool,
}

impl Hm1Newton {
    pub fn new(n: usize, solver: &mut dyn LinearSolver) -> Hm1Newton {
        let z = || vec![0.0; n];
        let has_pinv = solver.pseudo_inverse(&z(), &mut z());
        Hm1Newton {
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
            has_pinv,
        }
    }

    /// One step of length `dt` from `h` into `(out_c, out_d)`: BDF2 when order 2 and a previous
    /// level exist, backward Euler otherwise.
    pub fn solve_step(
        &mut self,
        scene: &Scene,
        solver: &mut dyn LinearSolver,
        p: &StepParams,
        h: &History,
        dt: f64,
        (out_c, out_d): (&mut [f64], &mut [f64]),
    ) -> Result<SolveCost, NewtonError> {
        let fe = &*scene.free_energy;
        let (m, v, n, total) = (scene.mobility, &scene.volume[..], h.c.len(), p.total_volume);
        let bdf = Bdf::new(dt, h.prev.filter(|_| p.order == 2).map(|q| q.1));
        let tau = dt * m / bdf.g0;
        let kappa = scene.kappa + if bdf.second { p.dd * dt * m } else { 0.0 };
        let dd_t = kappa - scene.kappa;
        let w = self;
        // g = f_cave'(extrapolated c) + A Δt M L cⁿ (the Douglas–Dupont term's explicit half).
        scene.laplacian.apply_serial(h.c, &mut w.lx);
        let pc = h.prev.map(|p| p.0).unwrap_or(h.c);
        for i in 0..n {
            let ce = h.c[i] + bdf.omega * (h.c[i] - pc[i]);
            w.g[i] = fe.cave_df(ce) + dd_t * w.lx[i];
        }
        // Newton starts from the extrapolation of the history (at order 1 too); then
        // e = K⁺(x − b) = (r − k) d with d = K⁺(cⁿ − cⁿ⁻¹).
        let r = h.prev.map_or(0.0, |(_, dt_prev)| dt / dt_prev);
        let r = binary_start(h.c, pc, bdf.k, r, &mut w.b, &mut w.x);
        for i in 0..n {
            w.e[i] = (r - bdf.k) * h.d[i];
        }
        if let (Some(guess), true) = (h.guess, w.has_pinv) {
            w.x.copy_from_slice(guess);
            for i in 0..n {
                w.y[i] = w.x[i] - w.b[i];
            }
            project(v, total, &mut w.y);
            solver.pseudo_inverse(&w.y, &mut w.e);
        }
        // The preconditioner's constant d̄ from f_vex'' at cⁿ; with K⁺, again whenever a Newton
        // iterate first spans decades of f_vex'' (a step into a deep quench's separation).
        for i in 0..n {
            w.dvex[i] = fe.vex_d2f(h.c[i]);
        }
        let (spread, dbar) = preconditioner_constant(&w.dvex, v, total, kappa, w.has_pinv);
        solver.prepare(tau * dbar, tau * kappa)?;
        let nu = jacobi_threshold(scene, tau, kappa);
        let mut problem = Problem {
            scene,
            solver,
            w: &mut *w,
            tau,
            kappa,
            total,
            nu,
            spread,
            straight: p.newton.straight,
        };
        let cost = super::solve(&mut problem, &p.newton)?;
        restore_mass(v, h.c, &w.x, out_c);
        for i in 0..n {
            out_d[i] = w.e[i] + bdf.k * h.d[i];
        }
        Ok(cost)
    }
}

/// ν: f_vex'' where it dominates A's off-diagonal part K⁺/τ + κK: above all of κK's largest
/// symbol, and above a fraction of K⁺/τ's (a vector on a bulk patch meets far less of K⁺ than
/// its longest mode).
fn jacobi_threshold(scene: &Scene, tau: f64, kappa: f64) -> f64 {
    let l = &scene.lattice;
    let len = (0..l.dim()).map(|a| l.box_length(a)).fold(0.0, f64::max);
    let lam1 = scene.stencil.symbol([2.0 * PI / len, 0.0, 0.0]).abs();
    let kz = if l.dim() == 3 { PI / l.spacing } else { 0.0 };
    let lmax = scene
        .stencil
        .symbol([PI / l.spacing, PI / l.spacing, kz])
        .abs();
    (JACOBI_FRACTION / (tau * lam1)).max(kappa * lmax)
}

/// One step's equation at the current iterate `w.x`, with `w.e` = K⁺(x − b).
struct Problem<'s, 'w> {
    scene: &'s Scene,
    solver: &'s mut dyn LinearSolver,
    w: &'w mut Hm1Newton,
    tau: f64,
    kappa: f64,
    total: f64,
    /// The Jacobi rows' threshold, and whether f_vex'' spans decades (Jacobi rows on).
    nu: f64,
    spread: bool,
    straight: f64,
}

impl NewtonProblem for Problem<'_, '_> {
    const TEST: Test = Test::Taken;
    const DOMAIN: &'static str = "(0, 1)";

    /// μ(x), the gradient of Φ (rhs = −(e/τ + P μ)), D = f_vex''(x) and the Jacobi rows.
    fn linearise(&mut self) -> Result<(), NewtonError> {
        let (fe, w, nu) = (&*self.scene.free_energy, &mut *self.w, self.nu);
        let v = &self.scene.volume[..];
        self.scene.laplacian.apply_serial(&w.x, &mut w.lx);
        for i in 0..w.x.len() {
            let x = w.x[i];
            w.mu[i] = fe.vex_df(x) + w.g[i] - self.kappa * w.lx[i];
            w.rhs[i] = -(w.e[i] / self.tau + w.mu[i]);
            w.dvex[i] = fe.vex_d2f(x);
            w.jacobi[i] = if w.dvex[i] > nu {
                1.0 / (w.dvex[i] + nu)
            } else {
                0.0
            };
        }
        if w.has_pinv && !self.spread {
            let (now, dbar) = preconditioner_constant(&w.dvex, v, self.total, self.kappa, true);
            if now {
                self.spread = true;
                self.solver
                    .prepare(self.tau * dbar, self.tau * self.kappa)?;
            }
        }
        project(v, self.total, &mut w.rhs);
        Ok(())
    }

    /// Where f_vex'' spans decades, loose Krylov solves stall Newton.
    fn stiff(&self) -> bool {
        self.spread
    }

    fn solve(&mut self, forcing: f64, max: usize) -> Result<Krylov, NewtonError> {
        let w = &mut *self.w;
        let sys = HmOneSystem {
            laplacian: &self.scene.laplacian,
            volume: &self.scene.volume,
            total_volume: self.total,
            d: &w.dvex,
            tau: self.tau,
            kappa: self.kappa,
        };
        let (rhs, delta, delta_t) = (&w.rhs, &mut w.delta, &mut w.delta_t);
        let cg = if w.has_pinv {
            let jacobi = self.spread.then_some(&w.jacobi[..]);
            w.cg.solve_split(&sys, self.solver, jacobi, rhs, forcing, max, delta, delta_t)?
        } else {
            w.cg.solve(&sys, self.solver, rhs, forcing, max, delta, delta_t)?
        };
        project(&self.scene.volume, self.total, &mut w.delta);
        Ok(Krylov {
            iterations: cg.iterations,
            relative: cg.relative,
        })
    }

    fn size(&mut self) -> Size {
        Size::binary(&self.w.x, &self.w.delta)
    }

    fn take_whole(&mut self) {
        let w = &mut *self.w;
        add(&mut w.x, &w.delta);
        add(&mut w.e, &w.delta_t);
    }

    fn damp(&mut self, size: Size) -> Result<Option<Taken>, NewtonError> {
        let (theta, err, applied) = if self.w.has_pinv && size.big > self.straight {
            self.curved_update()
        } else if self.w.has_pinv {
            // A small step: the plain Newton step, where Newton converges fast.
            let w = &mut *self.w;
            let (mut err, mut change): (f64, f64) = (0.0, 0.0);
            for i in 0..w.x.len() {
                let (x, dx) = (w.x[i], w.delta[i]);
                err = err.max((dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / (x * (1.0 - x)));
                change = change.max(dx.abs());
                w.x[i] = x + dx;
                w.e[i] += w.delta_t[i];
            }
            (1.0, err, change)
        } else {
            self.straight_update()
        };
        Ok(Some(Taken {
            theta,
            applied,
            err,
            residual: None,
        }))
    }

    fn inside(&self) -> bool {
        self.w.x.iter().all(|&x| x > 0.0 && x < 1.0)
    }
}

impl Problem<'_, '_> {
    /// Φ(x) up to the constant ⟨b, ·⟩ terms that cancel in differences:
    /// ⟨x − b, e⟩/(2τ) + Σ V [f_vex(x) + g x] − (κ'/2) ⟨x, L x⟩, with `lc` = L x.
    fn objective(&self, c: &[f64], e: &[f64], lc: &[f64]) -> f64 {
        let (fe, v, w) = (&*self.scene.free_energy, &self.scene.volume[..], &*self.w);
        let mut p = 0.0;
        for i in 0..c.len() {
            p += v[i]
                * ((c[i] - w.b[i]) * e[i] / (2.0 * self.tau) + fe.vex_f(c[i]) + w.g[i] * c[i]
                    - 0.5 * self.kappa * c[i] * lc[i]);
        }
        p
    }

    /// The update along the logit curve with Armijo backtracking on Φ. Returns (θ, relative
    /// change, largest change) and moves `x`, `e`.
    fn curved_update(&mut self) -> (f64, f64, f64) {
        let v = &self.scene.volume[..];
        let n = self.w.x.len();
        let w = &mut *self.w;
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
        let phi0 = self.objective(&self.w.x, &self.w.e, &self.w.lx);
        let mut m0 = 0.0;
        for i in 0..n {
            m0 += v[i] * self.w.x[i];
        }
        // Every trial is kept: after the last halving the step is the last point tried.
        let theta = backtrack(1.0, 40, |theta| {
            self.curve_point(theta, lam1, m0);
            let w = &*self.w;
            let phi1 = self.objective(&w.ctrial, &w.et, &w.lc);
            let negligible = -slope0 * theta <= 1e-13 * phi0.abs().max(1.0);
            phi1 <= phi0 + 1e-4 * theta * slope0 || negligible
        })
        .unwrap_or(0.5f64.powi(40));
        let w = &mut *self.w;
        let (mut err, mut change): (f64, f64) = (0.0, 0.0);
        for i in 0..n {
            let x = w.x[i];
            let dx = w.ctrial[i] - x;
            err = err.max((dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / (x * (1.0 - x)));
            change = change.max(dx.abs());
            w.x[i] = w.ctrial[i];
            w.e[i] += w.yt[i];
        }
        (theta, err, change)
    }

    /// `ctrial` = c(θ) with λ from Newton on the mass (monotone in λ), its K⁺ increment `yt`,
    /// `et` = e + yt and `lc` = L c(θ).
    fn curve_point(&mut self, theta: f64, lam1: f64, m0: f64) {
        let (v, w) = (&self.scene.volume[..], &mut *self.w);
        let n = w.x.len();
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
        project(v, self.total, &mut w.y);
        self.solver.pseudo_inverse(&w.y, &mut w.yt);
        for i in 0..n {
            w.et[i] = w.e[i] + w.yt[i];
        }
        self.scene.laplacian.apply_serial(&w.ctrial, &mut w.lc);
    }

    /// Without K⁺: the straight step cut at `TO_BOUNDARY` of the distance to 0 or 1, shortened
    /// further where Φ'(θ) = ⟨(e + θ δ̃)/τ + μ(x + θ δ), δ⟩ (convex in θ, Φ'(0) < 0) turns
    /// positive. Returns (θ, relative change, largest change) and moves `x`, `e`.
    fn straight_update(&mut self) -> (f64, f64, f64) {
        let (fe, v, kappa, tau) = (
            &*self.scene.free_energy,
            &self.scene.volume[..],
            self.kappa,
            self.tau,
        );
        let w = &mut *self.w;
        let n = w.x.len();
        let mut theta: f64 = 1.0;
        for i in 0..n {
            let (x, dx) = (w.x[i], w.delta[i]);
            if dx < 0.0 {
                theta = theta.min(TO_BOUNDARY * x / -dx);
            } else if dx > 0.0 {
                theta = theta.min(TO_BOUNDARY * (1.0 - x) / dx);
            }
        }
        let slope0 = -vdot(v, &w.rhs, &w.delta);
        if slope0 < 0.0 {
            self.scene.laplacian.apply_serial(&w.delta, &mut w.ldelta);
            let slope = |th: f64, w: &Hm1Newton| {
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
        let (mut err, mut change): (f64, f64) = (0.0, 0.0);
        for i in 0..n {
            let x = w.x[i];
            let dx = theta * w.delta[i];
            err = err.max((dx.abs() - 4.0 * f64::EPSILON * x).max(0.0) / (x * (1.0 - x)));
            change = change.max(dx.abs());
            w.x[i] = x + dx;
            w.e[i] += theta * w.delta_t[i];
        }
        (theta, err, change)
    }
}

/// Whether f_vex'' (`d`) spans decades, so that the preconditioner takes Jacobi rows (only
/// where the solver has K⁺), and its constant d̄ on the ladder: the V-weighted mean of f_vex'',
/// or with Jacobi rows the geometric mean of the smallest f_vex'' and that plus the operator's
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
    (spread, ladder(dbar))
}

fn vdot(v: &[f64], a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for i in 0..a.len() {
        s += v[i] * a[i] * b[i];
    }
    s
}
