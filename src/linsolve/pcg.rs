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
//!
//! [`iterate`] is the one CG loop of the crate: these solves and the `"cg"` solver kind
//! (`sparse::Cg`) each give it their products, preconditioner and stopping tests ([`Steps`]),
//! so each keeps its own arithmetic in its own order.

// Index loops over several equally long vectors read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use super::{LinearSolver, Multiplier, SolveError};
use crate::operators::Laplacian;

/// Iterations without halving the residual after which CG stops (round-off floor).
const STAGNATION: u64 = 40;

/// What one iteration of preconditioned CG does to its vectors, for the one loop [`iterate`]:
/// each solver keeps its own products, inner products and tests, in its own order.
pub(crate) trait Steps {
    /// `q = A p`; returns ⟨p, q⟩.
    fn apply(&mut self) -> Result<f64, SolveError>;
    /// The error if ⟨p, A p⟩ = `pq` (with ⟨r, z⟩ = `rz`, at iteration `it`) is a breakdown.
    fn breakdown(&self, it: usize, pq: f64, rz: f64) -> Option<SolveError>;
    /// `x += α p`, `r −= α q`.
    fn advance(&mut self, alpha: f64);
    /// After the step of iteration `it`: stop, restart the directions, or go on with z = B r.
    fn measure(&mut self, it: usize) -> Result<Next, SolveError>;
    /// `p = z + β p`.
    fn turn(&mut self, beta: f64);
}

/// What [`Steps::measure`] decided.
pub(crate) enum Next {
    Stop,
    /// The directions restart from z (p = z), with this ⟨r, z⟩.
    Restart(f64),
    /// The next direction from z, with this ⟨r, z⟩.
    Continue(f64),
}

/// Preconditioned conjugate gradients from a first direction with ⟨r, z⟩ = `rz`: at most
/// `max_iterations` iterations; the iteration it stopped at, `None` if it ran out.
pub(crate) fn iterate(
    s: &mut impl Steps,
    mut rz: f64,
    max_iterations: usize,
) -> Result<Option<usize>, SolveError> {
    for it in 1..=max_iterations {
        let pq = s.apply()?;
        if let Some(e) = s.breakdown(it, pq, rz) {
            return Err(e);
        }
        let alpha = rz / pq;
        s.advance(alpha);
        match s.measure(it)? {
            Next::Stop => return Ok(Some(it)),
            Next::Restart(r) => rz = r,
            Next::Continue(rz_new) => {
                let beta = rz_new / rz;
                rz = rz_new;
                s.turn(beta);
            }
        }
    }
    Ok(None)
}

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

/// `y += a x` (`y − a x` as `y + (−a) x` is bitwise `y − a x`).
fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += a * x);
}

/// `p = z + β p`.
fn turn(beta: f64, z: &[f64], p: &mut [f64]) {
    p.iter_mut().zip(z).for_each(|(p, z)| *p = z + beta * *p);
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
    ) -> Result<(), SolveError> {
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
    ) -> Result<(), SolveError> {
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
    ) -> Result<CgStats, SolveError> {
        let form = Form::Split { jacobi };
        self.run(sys, pre, form, rhs, tol, max_iterations, [delta, delta_t])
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
    ) -> Result<CgStats, SolveError> {
        let form = Form::Carried;
        self.run(sys, pre, form, rhs, tol, max_iterations, [delta, delta_t])
    }

    /// `solve` or `solve_split`, as `form` says: δ = 0, the first direction, then [`iterate`].
    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        sys: &HmOneSystem,
        pre: &mut dyn LinearSolver,
        form: Form,
        rhs: &[f64],
        tol: f64,
        max_iterations: usize,
        [delta, delta_t]: [&mut [f64]; 2],
    ) -> Result<CgStats, SolveError> {
        delta.iter_mut().for_each(|x| *x = 0.0);
        delta_t.iter_mut().for_each(|x| *x = 0.0);
        self.r.copy_from_slice(rhs);
        let mut steps = HmOneSteps {
            cg: self,
            sys,
            pre,
            form,
            delta,
            delta_t,
            inv_tau: 1.0 / sys.tau,
            tol,
            rz0: 0.0,
            stats: CgStats::default(),
            best: (1.0, 0),
        };
        steps.precondition()?;
        let cg = &mut *steps.cg;
        cg.p.copy_from_slice(&cg.z);
        if let Form::Carried = steps.form {
            cg.pt.copy_from_slice(&cg.zt);
        }
        let rz = vdot(sys.volume, &cg.r, &cg.z);
        steps.rz0 = rz;
        steps.stats = CgStats {
            iterations: 0,
            relative: 1.0,
            converged: rz <= 0.0,
        };
        if !rz.is_finite() {
            return Err(SolveError::NonFinite("CG: non-finite residual".into()));
        }
        if rz <= 0.0 {
            return Ok(steps.stats);
        }
        iterate(&mut steps, rz, max_iterations)?;
        Ok(steps.stats)
    }
}

/// How `HmOneCg` gets K⁺p and preconditions.
#[derive(Clone, Copy)]
enum Form<'j> {
    /// `solve`: p̃ = K⁺p carried by the recurrence, the preconditioner A₀⁻¹ (`precondition`).
    Carried,
    /// `solve_split`: p̃ from the solver's K⁺, the split preconditioner (`split_precondition`),
    /// and a stop on stagnation.
    Split { jacobi: Option<&'j [f64]> },
}

/// One `HmOneCg` solve in progress, as [`Steps`].
struct HmOneSteps<'a, 's, 'j> {
    cg: &'a mut HmOneCg,
    sys: &'a HmOneSystem<'s>,
    pre: &'a mut dyn LinearSolver,
    form: Form<'j>,
    delta: &'a mut [f64],
    delta_t: &'a mut [f64],
    inv_tau: f64,
    tol: f64,
    /// ⟨r, z⟩ at the start.
    rz0: f64,
    stats: CgStats,
    /// The lowest relative residual that halved the one before it, and its iteration.
    best: (f64, u64),
}

impl HmOneSteps<'_, '_, '_> {
    /// `z = B r` (and z̃ for `Carried`).
    fn precondition(&mut self) -> Result<(), SolveError> {
        match self.form {
            Form::Carried => self.cg.precondition(self.sys, self.pre),
            Form::Split { jacobi } => self.cg.split_precondition(self.sys, self.pre, jacobi),
        }
    }
}

impl Steps for HmOneSteps<'_, '_, '_> {
    fn apply(&mut self) -> Result<f64, SolveError> {
        let (cg, sys, inv_tau) = (&mut *self.cg, self.sys, self.inv_tau);
        let (n, v) = (cg.p.len(), sys.volume);
        match self.form {
            Form::Carried => {
                // q = A p = p̃/τ + P (D p + κ K p)
                sys.laplacian.apply_serial(&cg.p, &mut cg.w);
                let (p, pt, w, q) = (&cg.p[..n], &cg.pt[..n], &cg.w[..n], &mut cg.q[..n]);
                let (d, kappa) = (&sys.d[..n], sys.kappa);
                for i in 0..n {
                    q[i] = pt[i] * inv_tau + d[i] * p[i] - kappa * w[i];
                }
                project(v, sys.total_volume, &mut cg.q);
                Ok(vdot(v, &cg.p, &cg.q))
            }
            Form::Split { .. } => {
                // p̃ = K⁺p and w = K p.
                if !self.pre.apply_pair(
                    &cg.p,
                    (Multiplier::PseudoInverse, &mut cg.pt),
                    Some((Multiplier::MinusLaplacian, &mut cg.w)),
                ) {
                    return Err(SolveError::Misuse(format!(
                        "the {} solver cannot apply (−L)⁺",
                        self.pre.name()
                    )));
                }
                // ⟨p, A p⟩ as a sum of its non-negative parts (p is mean-free, so P drops out):
                // with D spanning 30 decades, ⟨p, P q⟩ after the projection can lose every digit.
                let (p, pt, w, q) = (&cg.p[..n], &cg.pt[..n], &cg.w[..n], &mut cg.q[..n]);
                let (d, v, kappa) = (&sys.d[..n], &v[..n], sys.kappa);
                let mut pq = 0.0;
                for i in 0..n {
                    let (pi, di) = (p[i], d[i]);
                    pq += v[i] * (pi * pt[i] * inv_tau + di * pi * pi + kappa * pi * w[i]);
                    q[i] = pt[i] * inv_tau + di * pi + kappa * w[i];
                }
                project(v, sys.total_volume, &mut cg.q);
                Ok(pq)
            }
        }
    }

    fn breakdown(&self, _it: usize, pq: f64, _rz: f64) -> Option<SolveError> {
        (pq.is_nan() || pq <= 0.0)
            .then(|| SolveError::Breakdown(format!("CG breakdown: ⟨p, A p⟩ = {pq:e}")))
    }

    fn advance(&mut self, alpha: f64) {
        let cg = &mut *self.cg;
        axpy(alpha, &cg.p, self.delta);
        axpy(alpha, &cg.pt, self.delta_t);
        axpy(-alpha, &cg.q, &mut cg.r);
    }

    fn measure(&mut self, _it: usize) -> Result<Next, SolveError> {
        self.stats.iterations += 1;
        self.precondition()?;
        let rz_new = vdot(self.sys.volume, &self.cg.r, &self.cg.z);
        let stats = &mut self.stats;
        stats.relative = (rz_new.max(0.0) / self.rz0).sqrt();
        if stats.relative <= self.tol {
            stats.converged = true;
            return Ok(Next::Stop);
        }
        if let Form::Split { .. } = self.form {
            let (best, best_at) = &mut self.best;
            if stats.relative < 0.5 * *best {
                (*best, *best_at) = (stats.relative, stats.iterations);
            }
            // No halving in `STAGNATION` iterations: the round-off floor.
            if stats.iterations > *best_at + STAGNATION {
                return Ok(Next::Stop);
            }
        }
        Ok(Next::Continue(rz_new))
    }

    fn turn(&mut self, beta: f64) {
        let cg = &mut *self.cg;
        turn(beta, &cg.z, &mut cg.p);
        if let Form::Carried = self.form {
            turn(beta, &cg.zt, &mut cg.pt);
        }
    }
}
