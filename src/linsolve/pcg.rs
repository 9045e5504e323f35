//! Preconditioned conjugate gradients for the Newton systems of the convex-splitting scheme, in
//! the H⁻¹ form.
//!
//! With K = −L (positive semi-definite, self-adjoint in ⟨a, b⟩ = Σ V_i a_i b_i) and τ = Δt M, the
//! Newton matrix is `J = I + τ K (D + κ K)`, D = diag f_vex''(c) > 0. On mean-free vectors
//! (Σ V_i u_i = 0) the equivalent operator
//!
//! ```text
//! A = K⁺/τ + P (D + κ K) P          (P the V-orthogonal projection on mean-free vectors)
//! ```
//!
//! is symmetric positive definite, so CG applies. The preconditioner is the same operator with
//! D replaced by a constant d̄: `A₀ = K⁺ J₀ / τ` with `J₀ = I − τ d̄ L + τ κ L²`, which the FFT,
//! Fourier-banded and direct solvers invert exactly, so `A₀⁻¹ r = τ J₀⁻¹ K r`.
//!
//! K⁺ is never applied. CG needs `A p = K⁺p/τ + P B p`, and K⁺p is carried by the recurrence
//! itself: `K⁺ z = τ J₀⁻¹ P r` for the preconditioned residual (J₀ commutes with K), so every
//! search direction p comes with p̃ = K⁺ p, and the solution δ with δ̃ = K⁺ δ, at the price of a
//! second preconditioner solve per iteration. This is exact when the preconditioner solve is
//! (FFT, Fourier-banded, direct); δ̃ is what the Newton iteration needs to evaluate its
//! objective's H⁻¹ term. Every work vector is allocated once.

// Index loops over several equally long vectors read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use super::{LinearSolver, Multiplier};
use crate::operators::Laplacian;

/// Iterations without halving the residual after which CG stops (round-off floor).
const STAGNATION: u64 = 40;

pub struct HmOneCg {
    r: Vec<f64>,
    z: Vec<f64>,
    zt: Vec<f64>,
    p: Vec<f64>,
    pt: Vec<f64>,
    q: Vec<f64>,
    w: Vec<f64>,
    /// The residual on the rows the split preconditioner gives to A₀⁻¹.
    sr: Vec<f64>,
}

/// The system: `A δ = rhs` with `A = K⁺/τ + P (D + κ K) P`.
pub struct HmOneSystem<'s> {
    pub laplacian: &'s Laplacian,
    pub volume: &'s [f64],
    pub total_volume: f64,
    pub d: &'s [f64],
    pub tau: f64,
    pub kappa: f64,
}

/// Outcome of one solve.
#[derive(Clone, Copy, Debug, Default)]
pub struct CgStats {
    pub iterations: u64,
    /// Preconditioned residual norm √⟨r, A₀⁻¹ r⟩ at the end, relative to the start.
    pub relative: f64,
    pub converged: bool,
}

fn vdot(v: &[f64], a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for i in 0..a.len() {
        s += v[i] * a[i] * b[i];
    }
    s
}

/// Remove the V-weighted mean.
pub(crate) fn project(v: &[f64], total: f64, x: &mut [f64]) {
    let mut m = 0.0;
    for i in 0..x.len() {
        m += v[i] * x[i];
    }
    let m = m / total;
    x.iter_mut().for_each(|x| *x -= m);
}

impl HmOneCg {
    pub fn new(n: usize) -> Self {
        HmOneCg {
            r: vec![0.0; n],
            z: vec![0.0; n],
            zt: vec![0.0; n],
            p: vec![0.0; n],
            pt: vec![0.0; n],
            q: vec![0.0; n],
            w: vec![0.0; n],
            sr: vec![0.0; n],
        }
    }

    /// `z = τ J₀⁻¹ K r`, `z̃ = τ J₀⁻¹ r` (r mean-free), both projected.
    fn precondition(
        &mut self,
        sys: &HmOneSystem,
        pre: &mut dyn LinearSolver,
    ) -> Result<(), String> {
        let tau = sys.tau;
        let fused = pre.apply_pair(
            &self.r,
            (Multiplier::SolveMinusLaplacian, &mut self.z),
            Some((Multiplier::Solve, &mut self.zt)),
        );
        if fused {
            self.z.iter_mut().for_each(|z| *z *= tau);
            self.zt.iter_mut().for_each(|z| *z *= tau);
        } else {
            sys.laplacian.apply_serial(&self.r, &mut self.w);
            self.w.iter_mut().for_each(|w| *w *= -tau);
            pre.solve(&self.w, &mut self.z)?;
            for i in 0..self.r.len() {
                self.w[i] = tau * self.r[i];
            }
            pre.solve(&self.w, &mut self.zt)?;
        }
        project(sys.volume, sys.total_volume, &mut self.z);
        project(sys.volume, sys.total_volume, &mut self.zt);
        Ok(())
    }

    /// `z = B r`: Jacobi on the rows where `jacobi` ≠ 0, A₀⁻¹ of the rest of r on the others;
    /// A₀⁻¹ alone without `jacobi`.
    fn split_precondition(
        &mut self,
        sys: &HmOneSystem,
        pre: &mut dyn LinearSolver,
        jacobi: Option<&[f64]>,
    ) -> Result<(), String> {
        let (v, total, tau) = (sys.volume, sys.total_volume, sys.tau);
        match jacobi {
            None => self.sr.copy_from_slice(&self.r),
            Some(s) => {
                for i in 0..self.r.len() {
                    self.sr[i] = if s[i] > 0.0 { 0.0 } else { self.r[i] };
                }
                project(v, total, &mut self.sr);
            }
        }
        // A₀⁻¹ sr = τ J₀⁻¹ K sr.
        if pre.apply_pair(
            &self.sr,
            (Multiplier::SolveMinusLaplacian, &mut self.z),
            None,
        ) {
            self.z.iter_mut().for_each(|z| *z *= tau);
        } else {
            sys.laplacian.apply_serial(&self.sr, &mut self.w);
            self.w.iter_mut().for_each(|w| *w *= -tau);
            pre.solve(&self.w, &mut self.z)?;
        }
        if let Some(s) = jacobi {
            for i in 0..self.r.len() {
                if s[i] > 0.0 {
                    self.z[i] = s[i] * self.r[i];
                }
            }
        }
        project(v, total, &mut self.z);
        Ok(())
    }

    /// Like `solve`, for a solver that applies K⁺ exactly (`LinearSolver::pseudo_inverse`), with
    /// a preconditioner that can also see a variable D: `jacobi` is 1/(D_i + ν) on the rows R
    /// where D_i > ν (ν the size of the off-diagonal part), 0 elsewhere, and
    /// `B = P (S_R + χ_I A₀⁻¹ χ_I) P` (`split_precondition`, χ_I the other rows). In the bulk
    /// phases of a deep quench (D up to 10⁸) A is nearly diagonal, and Jacobi solves those rows,
    /// where A₀⁻¹ would over-correct by D/d̄; A₀⁻¹ solves the interfaces. B is V-self-adjoint
    /// and positive definite on mean-free vectors for any R, so this is still PCG. CG also stops
    /// when the residual has not halved in `STAGNATION` iterations (round-off floor); Newton
    /// judges the update it gets.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn solve_split(
        &mut self,
        sys: &HmOneSystem,
        pre: &mut dyn LinearSolver,
        jacobi: Option<&[f64]>,
        rhs: &[f64],
        tol: f64,
        max_iterations: usize,
        delta: &mut [f64],
        delta_t: &mut [f64],
    ) -> Result<CgStats, String> {
        let n = rhs.len();
        let v = sys.volume;
        let total = sys.total_volume;
        delta.iter_mut().for_each(|x| *x = 0.0);
        delta_t.iter_mut().for_each(|x| *x = 0.0);
        self.r.copy_from_slice(rhs);
        self.split_precondition(sys, pre, jacobi)?;
        self.p.copy_from_slice(&self.z);
        let mut rz = vdot(v, &self.r, &self.z);
        let rz0 = rz;
        let mut stats = CgStats {
            iterations: 0,
            relative: 1.0,
            converged: rz0 <= 0.0,
        };
        if !rz0.is_finite() {
            return Err("CG: non-finite residual".into());
        }
        if rz0 <= 0.0 {
            return Ok(stats);
        }
        let inv_tau = 1.0 / sys.tau;
        let (mut best, mut best_at) = (1.0f64, 0u64);
        for _ in 0..max_iterations {
            if stats.iterations > best_at + STAGNATION {
                break;
            }
            // p̃ = K⁺p and w = K p.
            if !pre.apply_pair(
                &self.p,
                (Multiplier::PseudoInverse, &mut self.pt),
                Some((Multiplier::MinusLaplacian, &mut self.w)),
            ) {
                return Err(format!("the {} solver cannot apply (−L)⁺", pre.name()));
            }
            // ⟨p, A p⟩ as a sum of its non-negative parts (p is mean-free, so P drops out): with
            // D spanning 30 decades, ⟨p, P q⟩ after the projection can lose every digit.
            let mut pq = 0.0;
            for i in 0..n {
                let (pi, di) = (self.p[i], sys.d[i]);
                pq +=
                    v[i] * (pi * self.pt[i] * inv_tau + di * pi * pi + sys.kappa * pi * self.w[i]);
                self.q[i] = self.pt[i] * inv_tau + di * pi + sys.kappa * self.w[i];
            }
            project(v, total, &mut self.q);
            if pq.is_nan() || pq <= 0.0 {
                return Err(format!("CG breakdown: ⟨p, A p⟩ = {pq:e}"));
            }
            let alpha = rz / pq;
            for i in 0..n {
                delta[i] += alpha * self.p[i];
                delta_t[i] += alpha * self.pt[i];
                self.r[i] -= alpha * self.q[i];
            }
            stats.iterations += 1;
            self.split_precondition(sys, pre, jacobi)?;
            let rz_new = vdot(v, &self.r, &self.z);
            stats.relative = (rz_new.max(0.0) / rz0).sqrt();
            if stats.relative <= tol {
                stats.converged = true;
                break;
            }
            if stats.relative < 0.5 * best {
                (best, best_at) = (stats.relative, stats.iterations);
            }
            let beta = rz_new / rz;
            rz = rz_new;
            for i in 0..n {
                self.p[i] = self.z[i] + beta * self.p[i];
            }
        }
        Ok(stats)
    }

    #[allow(clippy::too_many_arguments)]
    /// Solve `A δ = rhs` (rhs mean-free) from δ = 0 to the relative preconditioned residual `tol`,
    /// with `pre` prepared as `J₀`. Writes δ and δ̃ = K⁺δ.
    pub fn solve(
        &mut self,
        sys: &HmOneSystem,
        pre: &mut dyn LinearSolver,
        rhs: &[f64],
        tol: f64,
        max_iterations: usize,
        delta: &mut [f64],
        delta_t: &mut [f64],
    ) -> Result<CgStats, String> {
        let n = rhs.len();
        delta.iter_mut().for_each(|x| *x = 0.0);
        delta_t.iter_mut().for_each(|x| *x = 0.0);
        self.r.copy_from_slice(rhs);
        self.precondition(sys, pre)?;
        self.p.copy_from_slice(&self.z);
        self.pt.copy_from_slice(&self.zt);
        let v = sys.volume;
        let mut rz = vdot(v, &self.r, &self.z);
        let rz0 = rz;
        let mut stats = CgStats {
            iterations: 0,
            relative: 1.0,
            converged: rz0 <= 0.0,
        };
        if rz0 <= 0.0 || !rz0.is_finite() {
            if !rz0.is_finite() {
                return Err("CG: non-finite residual".into());
            }
            return Ok(stats);
        }
        let inv_tau = 1.0 / sys.tau;
        for _ in 0..max_iterations {
            // q = A p = p̃/τ + P (D p + κ K p)
            sys.laplacian.apply_serial(&self.p, &mut self.w);
            for i in 0..n {
                self.q[i] = self.pt[i] * inv_tau + sys.d[i] * self.p[i] - sys.kappa * self.w[i];
            }
            project(v, sys.total_volume, &mut self.q);
            let pq = vdot(v, &self.p, &self.q);
            if pq.is_nan() || pq <= 0.0 {
                return Err(format!("CG breakdown: ⟨p, A p⟩ = {pq:e}"));
            }
            let alpha = rz / pq;
            for i in 0..n {
                delta[i] += alpha * self.p[i];
                delta_t[i] += alpha * self.pt[i];
                self.r[i] -= alpha * self.q[i];
            }
            stats.iterations += 1;
            self.precondition(sys, pre)?;
            let rz_new = vdot(v, &self.r, &self.z);
            stats.relative = (rz_new.max(0.0) / rz0).sqrt();
            if stats.relative <= tol {
                stats.converged = true;
                break;
            }
            let beta = rz_new / rz;
            rz = rz_new;
            for i in 0..n {
                self.p[i] = self.z[i] + beta * self.p[i];
                self.pt[i] = self.zt[i] + beta * self.pt[i];
            }
        }
        Ok(stats)
    }
}
