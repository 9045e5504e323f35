//! Restarted flexible GMRES (FGMRES, Saad 1993) with right preconditioning, for the Newton
//! systems of the convex-splitting scheme under a variable mobility, which are not symmetric in
//! any inner product the code has at hand.
//!
//! Solves `A x = b` from x = 0: each cycle builds an orthonormal basis v₀ … v_m of the Krylov
//! space of `A P⁻¹` by modified Gram–Schmidt in the weighted inner product `⟨a, b⟩ = Σ w_i a_i b_i`
//! (the particle volumes), keeps the preconditioned vectors z_j = P⁻¹ v_j (so P⁻¹ may change
//! between applications, an inner iterative solve included), reduces the Hessenberg matrix with
//! Givens rotations, whose last entry is the residual norm, and moves x by `Z y` at the end of the
//! cycle. A restart starts again from the true residual `b − A x`. Every work vector is
//! allocated in `new`; `solve` allocates nothing.

// Index loops over several equally long vectors read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use super::SolveError;
use rayon::prelude::*;

/// Outcome of one solve.
#[derive(Clone, Copy, Debug, Default)]
pub struct GmresStats {
    /// Operator applications (one per Krylov vector; restarts add one each).
    pub iterations: u64,
    /// ‖b − A x‖ / ‖b‖ at the end, in the weighted norm (the recurrence's estimate).
    pub relative: f64,
    pub converged: bool,
}

pub struct Gmres {
    restart: usize,
    /// v₀ … v_m.
    v: Vec<Vec<f64>>,
    /// z_j = P⁻¹ v_j.
    z: Vec<Vec<f64>>,
    /// Hessenberg matrix, column j holding h_{0..=j+1, j}: (m+1) × m, column-major.
    h: Vec<f64>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
    y: Vec<f64>,
}

/// Entries per leaf of a dot's summation tree, and per task of an update.
const LEAF: usize = 1 << 14;
/// Vectors at least this long have their dots and updates in parallel (the NIPS scene's
/// 2 × 131 072 unknowns); shorter ones are not worth the tasks.
const PARALLEL_FROM: usize = 1 << 16;

/// Σ_i w_i a_i b_i over a summation tree fixed by the length alone (halves split at multiples of
/// `LEAF`), so the same bits serial or in parallel; the halves run in parallel for long vectors.
pub(crate) fn wdot(w: &[f64], a: &[f64], b: &[f64]) -> f64 {
    tree_dot(w, a, b, a.len() >= PARALLEL_FROM)
}

fn tree_dot(w: &[f64], a: &[f64], b: &[f64], par: bool) -> f64 {
    let n = a.len();
    if n <= LEAF {
        return leaf_dot(w, a, b);
    }
    let mid = (n / 2).div_ceil(LEAF) * LEAF;
    let ((wl, wr), (al, ar), (bl, br)) = (w.split_at(mid), a.split_at(mid), b.split_at(mid));
    let (l, r) = if par {
        rayon::join(|| tree_dot(wl, al, bl, par), || tree_dot(wr, ar, br, par))
    } else {
        (tree_dot(wl, al, bl, par), tree_dot(wr, ar, br, par))
    };
    l + r
}

/// Σ_i w_i a_i b_i in eight interleaved partial sums: one running sum would wait an addition's
/// latency per element (the compiler may not reorder floating-point sums), and these dots and
/// norms are a sixth of a ternary run.
fn leaf_dot(w: &[f64], a: &[f64], b: &[f64]) -> f64 {
    const LANES: usize = 8;
    let (w8, a8, b8) = (
        w.chunks_exact(LANES),
        a.chunks_exact(LANES),
        b.chunks_exact(LANES),
    );
    let tail: f64 = (w8
        .remainder()
        .iter()
        .zip(a8.remainder())
        .zip(b8.remainder()))
    .map(|((w, a), b)| w * a * b)
    .sum();
    let mut acc = [0.0; LANES];
    for ((w, a), b) in w8.zip(a8).zip(b8) {
        for k in 0..LANES {
            acc[k] += w[k] * a[k] * b[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// y += α x, in parallel tasks for long vectors (each entry on its own: the same bits).
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    let update = |(y, x): (&mut [f64], &[f64])| {
        y.iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x);
    };
    if y.len() >= PARALLEL_FROM {
        y.par_chunks_mut(LEAF)
            .zip(x.par_chunks(LEAF))
            .for_each(update);
    } else {
        update((y, x));
    }
}

/// `y += α x`, then Σ w_i y_i z_i (z = y where `None`) over `tree_dot`'s tree: modified
/// Gram–Schmidt's update and its next projection in one pass over y, with the bits of `axpy`
/// then `tree_dot`.
fn axpy_dot(alpha: f64, x: &[f64], y: &mut [f64], w: &[f64], z: Option<&[f64]>, par: bool) -> f64 {
    let n = y.len();
    if n <= LEAF {
        y.iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x);
        return leaf_dot(w, y, z.unwrap_or(y));
    }
    let mid = (n / 2).div_ceil(LEAF) * LEAF;
    let ((yl, yr), (xl, xr), (wl, wr)) = (y.split_at_mut(mid), x.split_at(mid), w.split_at(mid));
    let (zl, zr) = z.map(|z| z.split_at(mid)).unzip();
    let (l, r) = if par {
        rayon::join(
            || axpy_dot(alpha, xl, yl, wl, zl, par),
            || axpy_dot(alpha, xr, yr, wr, zr, par),
        )
    } else {
        (
            axpy_dot(alpha, xl, yl, wl, zl, par),
            axpy_dot(alpha, xr, yr, wr, zr, par),
        )
    };
    l + r
}

/// y *= α, as `axpy`.
fn scale(alpha: f64, y: &mut [f64]) {
    let update = |y: &mut [f64]| y.iter_mut().for_each(|y| *y *= alpha);
    if y.len() >= PARALLEL_FROM {
        y.par_chunks_mut(LEAF).for_each(update);
    } else {
        update(y);
    }
}

/// The `w`-weighted norm of `a`.
pub(crate) fn wnorm(w: &[f64], a: &[f64]) -> f64 {
    wdot(w, a, a).sqrt()
}

impl Gmres {
    /// Work space for systems of `n` unknowns and Krylov spaces of up to `restart` vectors.
    pub fn new(n: usize, restart: usize) -> Gmres {
        let m = restart.max(1);
        Gmres {
            restart: m,
            v: (0..=m).map(|_| vec![0.0; n]).collect(),
            z: (0..m).map(|_| vec![0.0; n]).collect(),
            h: vec![0.0; (m + 1) * m],
            cs: vec![0.0; m],
            sn: vec![0.0; m],
            g: vec![0.0; m + 1],
            y: vec![0.0; m],
        }
    }

    pub fn restart(&self) -> usize {
        self.restart
    }

    /// Solve `A x = b` from x = 0 until the residual is `tol` of ‖b‖ (weighted norm) or
    /// `max_iterations` operator applications are spent. `apply(u, out)` writes `A u`,
    /// `precondition(r, out)` writes (an approximation of) `P⁻¹ r`; either may fail, which ends
    /// the solve with its error. An unconverged result is returned with `converged = false`: the
    /// caller judges it.
    #[allow(clippy::too_many_arguments)]
    pub fn solve<A, P>(
        &mut self,
        weights: &[f64],
        mut apply: A,
        mut precondition: P,
        b: &[f64],
        tol: f64,
        max_iterations: usize,
        x: &mut [f64],
    ) -> Result<GmresStats, SolveError>
    where
        A: FnMut(&[f64], &mut [f64]) -> Result<(), SolveError>,
        P: FnMut(&[f64], &mut [f64]) -> Result<(), SolveError>,
    {
        let n = b.len();
        if self.v[0].len() != n || x.len() != n || weights.len() != n {
            return Err(SolveError::Misuse(format!(
                "GMRES: work space for {} unknowns, system of {n}",
                self.v[0].len()
            )));
        }
        let m = self.restart;
        x.iter_mut().for_each(|x| *x = 0.0);
        let bnorm = wdot(weights, b, b).sqrt();
        let mut stats = GmresStats {
            iterations: 0,
            relative: 0.0,
            converged: true,
        };
        if !bnorm.is_finite() {
            return Err(SolveError::NonFinite(
                "GMRES: non-finite right-hand side".into(),
            ));
        }
        if bnorm == 0.0 {
            return Ok(stats);
        }
        stats.converged = false;
        stats.relative = 1.0;
        self.v[0].copy_from_slice(b);
        let mut beta = bnorm;
        loop {
            // v₀ = r/β, g = β e₀.
            scale(1.0 / beta, &mut self.v[0]);
            self.g.iter_mut().for_each(|g| *g = 0.0);
            self.g[0] = beta;
            let mut k = 0;
            while k < m && (stats.iterations as usize) < max_iterations {
                let j = k;
                precondition(&self.v[j], &mut self.z[j])?;
                let (head, tail) = self.v.split_at_mut(j + 1);
                let w = &mut tail[0];
                apply(&self.z[j], w)?;
                stats.iterations += 1;
                let col = &mut self.h[j * (m + 1)..(j + 1) * (m + 1)];
                // Modified Gram–Schmidt, each update fused with the next projection (the last
                // with the norm).
                let mut dot = wdot(weights, w, &head[0]);
                for i in 0..=j {
                    col[i] = dot;
                    let next = head.get(i + 1).map(|v| &v[..]);
                    dot = axpy_dot(-col[i], &head[i], w, weights, next, n >= PARALLEL_FROM);
                }
                let hn = dot.sqrt();
                col[j + 1] = hn;
                if !hn.is_finite() {
                    return Err(SolveError::NonFinite(
                        "GMRES: non-finite Krylov vector".into(),
                    ));
                }
                if hn > 0.0 {
                    scale(1.0 / hn, w);
                }
                // The previous rotations on the new column, then the one that zeroes h_{j+1,j}.
                for i in 0..j {
                    let (a, c) = (col[i], col[i + 1]);
                    col[i] = self.cs[i] * a + self.sn[i] * c;
                    col[i + 1] = -self.sn[i] * a + self.cs[i] * c;
                }
                let (a, c) = (col[j], col[j + 1]);
                let r = a.hypot(c);
                let (cs, sn) = if r == 0.0 { (1.0, 0.0) } else { (a / r, c / r) };
                self.cs[j] = cs;
                self.sn[j] = sn;
                col[j] = r;
                col[j + 1] = 0.0;
                self.g[j + 1] = -sn * self.g[j];
                self.g[j] *= cs;
                k += 1;
                stats.relative = self.g[j + 1].abs() / bnorm;
                if stats.relative <= tol || hn == 0.0 {
                    break;
                }
            }
            // y = H⁻¹ g (upper triangular k × k), x += Z y.
            for i in (0..k).rev() {
                let mut s = self.g[i];
                for l in i + 1..k {
                    s -= self.h[l * (m + 1) + i] * self.y[l];
                }
                let d = self.h[i * (m + 1) + i];
                self.y[i] = if d != 0.0 { s / d } else { 0.0 };
            }
            for l in 0..k {
                axpy(self.y[l], &self.z[l], x);
            }
            if stats.relative <= tol {
                stats.converged = true;
                return Ok(stats);
            }
            if (stats.iterations as usize) >= max_iterations || k == 0 {
                return Ok(stats);
            }
            // Restart from the true residual.
            let (r, rest) = self.v.split_at_mut(1);
            apply(x, &mut rest[0])?;
            stats.iterations += 1;
            for p in 0..n {
                r[0][p] = b[p] - rest[0][p];
            }
            beta = wdot(weights, &r[0], &r[0]).sqrt();
            stats.relative = beta / bnorm;
            if !beta.is_finite() {
                return Err(SolveError::NonFinite("GMRES: non-finite residual".into()));
            }
            if stats.relative <= tol || beta == 0.0 {
                stats.converged = true;
                return Ok(stats);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A non-symmetric tridiagonal system against its solution by elimination, with restarts,
    /// a weighted inner product and Jacobi preconditioning.
    #[test]
    fn solves_a_nonsymmetric_system_with_restarts() {
        let n = 60;
        let (lo, di, up) = (-1.3, 4.0, -0.4);
        let mul = |u: &[f64], out: &mut [f64]| {
            for i in 0..n {
                let mut s = (di + 0.01 * i as f64) * u[i];
                if i > 0 {
                    s += lo * u[i - 1];
                }
                if i + 1 < n {
                    s += up * u[i + 1];
                }
                out[i] = s;
            }
        };
        let want: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).sin() + 0.1).collect();
        let mut b = vec![0.0; n];
        mul(&want, &mut b);
        let w: Vec<f64> = (0..n).map(|i| 1.0 + (i % 3) as f64).collect();
        let mut g = Gmres::new(n, 7);
        let mut x = vec![0.0; n];
        let st = g
            .solve(
                &w,
                |u, o| {
                    mul(u, o);
                    Ok(())
                },
                |r, z| {
                    for i in 0..n {
                        z[i] = r[i] / (di + 0.01 * i as f64);
                    }
                    Ok(())
                },
                &b,
                1e-12,
                500,
                &mut x,
            )
            .unwrap();
        assert!(st.converged, "{st:?}");
        assert!(st.iterations > 7, "restarted: {st:?}");
        let err = x
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-10, "error {err}");
    }

    /// A long dot is the same bits in parallel as serial (its tree is fixed by the length), and
    /// the plain sum to round-off.
    #[test]
    fn long_dots_are_the_same_serial_and_parallel() {
        let n = 3 * PARALLEL_FROM + 12_345;
        let f = |k: u64| {
            (0..n as u64)
                .map(|i| ((i * k + 7) % 1000) as f64 / 997.0 - 0.4)
                .collect::<Vec<f64>>()
        };
        let (w, a, b) = (f(3), f(11), f(29));
        let (par, serial) = (tree_dot(&w, &a, &b, true), tree_dot(&w, &a, &b, false));
        assert_eq!(par.to_bits(), serial.to_bits());
        let plain: f64 = (0..n).map(|i| w[i] * a[i] * b[i]).sum();
        let size: f64 = (0..n).map(|i| (w[i] * a[i] * b[i]).abs()).sum();
        assert!((par - plain).abs() <= 1e-14 * size, "{par} against {plain}");
    }
}
