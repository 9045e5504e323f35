//! Exact solver for a lattice periodic along all axes but one and bounded (free surfaces) along
//! that one: a 2D strip (the membrane scene) or a 3D film periodic in x and y. Along the periodic
//! axes the operator is translation invariant, so a Fourier transform along them (1D in a strip,
//! 2D over each layer of a film) splits `I − a L + b L²` into one small system per mode; across
//! the bounded axis each mode's Laplacian is banded (half-bandwidth = the kernel's reach in
//! spacings), so every mode is a banded SPD system of `nf` unknowns, factorised by banded
//! Cholesky in O(nf·w²). A refactorisation costs about a millisecond where a sparse Cholesky of
//! the whole operator costs seconds, so no factorisations need caching.
//!
//! The structure is checked, not assumed: `new` fails (and the caller falls back to a general
//! solver) unless every row of L equals the first one of its line shifted along the periodic
//! axis, mirror-symmetric along it (real mode matrices), and each mode matrix is symmetric. A
//! film's operator is translation invariant by construction (its layer stencils); `film` checks
//! the mode matrices' symmetry.

use super::{transform_lines, Audit, LinearSolver, Multiplier, SolveError, SolveStats};
use crate::operators::Laplacian;
use rayon::prelude::*;
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::f64::consts::PI;
use std::sync::Arc;

/// Factorisations kept (2.4 MB each for the membrane scene).
const CACHED: usize = 4;
/// Modes whose substitutions run side by side (`FourierBanded::substitute`).
const SIDE_BY_SIDE: usize = 4;

/// Bytes per particle the solver holds with a kernel reaching `reach` spacings across the free
/// axis: the cached factors, the factor of −L, the mode bands of L and L² (each about 2·reach + 1
/// doubles a particle), and four complex work arrays.
pub(crate) fn bytes_per_particle(reach: usize) -> f64 {
    let band = (2 * reach + 1) as f64;
    8.0 * band * (CACHED + 3) as f64 + 4.0 * 16.0
}

pub struct FourierBanded<'a> {
    /// Particles along the periodic axes ([np, 1] in a strip, [nx, ny] in a film), their
    /// product, and across the bounded axis.
    plane: [usize; 2],
    np: usize,
    nf: usize,
    /// A strip's periodic axis; a film's is x and y (0).
    periodic_axis: usize,
    /// Half-bandwidth of L across the bounded axis.
    w: usize,
    /// Modes solved: in a strip m = 0..=np/2 (mode np − m is the conjugate of m); in a film all
    /// np, numbered m = mx·ny + my.
    modes: usize,
    /// Mode Laplacians, banded: `lm[(m·nf + f)·(2w+1) + (d + w)] = L_m(f, f + d)`.
    lm: Vec<f64>,
    /// Their squares' lower bands, half-bandwidth q = 2w: `lm2[(m·nf + i)·(q+1) + k] = L_m²(i, i − k)`.
    lm2: Vec<f64>,
    /// Banded Cholesky factors of the mode systems for the last few (a, b), most recent last
    /// (SBDF2's half steps repeat theirs while Δt stays on one ladder value); half-bandwidth
    /// q = 2w: `factor[(m·nf + i)·(q+1) + k] = G_m(i, i − k)`.
    factors: Vec<((f64, f64), Vec<f64>)>,
    /// Transforms along x (every line of every layer) and, in a film, along y.
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    fwd_y: Option<Arc<dyn Fft<f64>>>,
    inv_y: Option<Arc<dyn Fft<f64>>>,
    /// Lines along the periodic axis, one per position across (`nf` lines of `np`); in a film
    /// each layer's plane, x fastest.
    lines: Vec<Complex64>,
    /// A film's layers transposed (y fastest), for the transform along y; empty in a strip.
    columns: Vec<Complex64>,
    /// The same data mode-major: `spec[m·nf + f]`.
    spec: Vec<Complex64>,
    /// One function of L applied to `spec` (`apply_pair`), mode-major like it.
    spec2: Vec<Complex64>,
    /// Banded Cholesky factors of `−L_m` (half-bandwidth w, laid out like `factors`), mode 0
    /// with row `nf/2` pinned (`PIN` added to its diagonal), for `pseudo_inverse`; `None` if a
    /// mode was not positive definite.
    pinv: Option<Vec<f64>>,
    /// FFT scratch, one per worker.
    scratch: Vec<Vec<Complex64>>,
    laplacian: &'a Laplacian,
    audit: Audit,
    work: [Vec<f64>; 2],
}

impl<'a> FourierBanded<'a> {
    /// `counts` of the lattice and which axis (0 or 1) is periodic; L must be the lattice's operator.
    pub fn new(
        laplacian: &'a Laplacian,
        counts: [usize; 2],
        periodic_axis: usize,
    ) -> Result<Self, SolveError> {
        let (np, nf) = (counts[periodic_axis], counts[1 - periodic_axis]);
        let m = laplacian.matrix();
        if m.nrows() != np * nf {
            return Err(SolveError::Unfit(format!(
                "operator has {} rows, lattice {} particles",
                m.nrows(),
                np * nf
            )));
        }
        let index = |p: usize, f: usize| {
            if periodic_axis == 0 {
                p + np * f
            } else {
                f + nf * p
            }
        };
        let coords = |i: usize| {
            let (a, b) = (i % counts[0], i / counts[0]);
            if periodic_axis == 0 {
                (a, b)
            } else {
                (b, a)
            }
        };
        let mut w = 0;
        for i in 0..np * nf {
            let f = coords(i).1;
            for &j in m.row(i).col_indices() {
                w = w.max(coords(j).1.abs_diff(f));
            }
        }
        if 2 * w + 1 > nf {
            return Err(SolveError::Unfit(format!(
                "the kernel reaches {w} spacings across an axis of {nf} particles"
            )));
        }
        let (table, tol) = Self::line_table(m, &coords, &index, [np, nf], w)?;
        let modes = np / 2 + 1;
        let lm = Self::mode_bands(&table, [np, nf], w, modes);
        Self::from_bands(laplacian, [np, 1], nf, periodic_axis, w, lm, tol)
    }

    /// The solver of a 3D film periodic in x and y (`counts` = [nx, ny, nz]), from the layer
    /// stencils of its operator: each mode's band is `L_m(f, j) = Σ w cos(kx dx + ky dy)` over
    /// the entries of layer f that reach layer j.
    pub fn film(laplacian: &'a Laplacian, counts: [usize; 3]) -> Result<Self, SolveError> {
        let layers = laplacian
            .layers()
            .filter(|l| l.plane() == [counts[0], counts[1]] && l.layer_count() == counts[2])
            .ok_or_else(|| {
                SolveError::Unfit("the operator has no layer stencils of this film".into())
            })?;
        let ([nx, ny], nf) = (layers.plane(), counts[2]);
        let np = nx * ny;
        let mut w = 0;
        let mut scale = 0.0f64;
        for f in 0..nf {
            for (_, _, j, v) in layers.stencil_of(f) {
                w = w.max(j.abs_diff(f));
                scale = scale.max(v.abs());
            }
        }
        if 2 * w + 1 > nf {
            return Err(SolveError::Unfit(format!(
                "the kernel reaches {w} spacings across an axis of {nf} particles"
            )));
        }
        let band = 2 * w + 1;
        let table = |n: usize, trig: fn(f64) -> f64| -> Vec<f64> {
            (0..n * n)
                .map(|k| trig(2.0 * PI * ((k / n) * (k % n) % n) as f64 / n as f64))
                .collect()
        };
        let (cx, sx, cy, sy) = (
            table(nx, f64::cos),
            table(nx, f64::sin),
            table(ny, f64::cos),
            table(ny, f64::sin),
        );
        let mut lm = vec![0.0; np * nf * band];
        lm.par_chunks_mut(nf * band)
            .enumerate()
            .for_each(|(mode, lm)| {
                let (mx, my) = (mode / ny, mode % ny);
                for f in 0..nf {
                    for (dx, dy, j, v) in layers.stencil_of(f) {
                        let (c, s) = (cx[mx * nx + dx], sx[mx * nx + dx]);
                        let (cc, ss) = (cy[my * ny + dy], sy[my * ny + dy]);
                        lm[f * band + j + w - f] += v * (c * cc - s * ss);
                    }
                }
            });
        let tol = 1e-12 * scale.max(f64::MIN_POSITIVE);
        Self::from_bands(laplacian, [nx, ny], nf, 0, w, lm, tol)
    }

    /// The rest of the solver from the mode bands `lm` (half-bandwidth w), after checking each
    /// mode matrix is symmetric to `tol` per periodic particle.
    fn from_bands(
        laplacian: &'a Laplacian,
        plane: [usize; 2],
        nf: usize,
        periodic_axis: usize,
        w: usize,
        lm: Vec<f64>,
        tol: f64,
    ) -> Result<Self, SolveError> {
        let band = 2 * w + 1;
        let np = plane[0] * plane[1];
        let modes = lm.len() / (nf * band);
        for mode in 0..modes {
            for f in 0..nf {
                for d in 1..=w.min(nf - 1 - f) {
                    let up = lm[(mode * nf + f) * band + w + d];
                    let down = lm[(mode * nf + f + d) * band + w - d];
                    if (up - down).abs() > tol * np as f64 {
                        return Err(SolveError::Unfit(format!(
                            "mode {mode} of the operator is not symmetric"
                        )));
                    }
                }
            }
        }
        let mut planner = FftPlanner::new();
        let [nx, ny] = plane;
        let (fwd, inv) = (planner.plan_fft_forward(nx), planner.plan_fft_inverse(nx));
        let (fwd_y, inv_y) = if ny > 1 {
            (
                Some(planner.plan_fft_forward(ny)),
                Some(planner.plan_fft_inverse(ny)),
            )
        } else {
            (None, None)
        };
        let scratch_len = [&fwd, &inv]
            .into_iter()
            .chain(fwd_y.iter().chain(&inv_y))
            .map(|t| t.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        let n = np * nf;
        let pinv = Self::factorise_minus_laplacian(&lm, nf, w, modes).ok();
        Ok(FourierBanded {
            plane,
            np,
            nf,
            periodic_axis,
            w,
            modes,
            lm2: {
                let q = 2 * w;
                let mut lm2 = vec![0.0; modes * nf * (q + 1)];
                lm2.par_chunks_mut(nf * (q + 1))
                    .zip(lm.par_chunks(nf * band))
                    .for_each(|(out, l)| Self::square_lower_band(l, nf, w, out));
                lm2
            },
            lm,
            factors: Vec::with_capacity(CACHED),
            fwd,
            inv,
            fwd_y,
            inv_y,
            lines: vec![Complex64::default(); n],
            columns: vec![Complex64::default(); if ny > 1 { n } else { 0 }],
            spec: vec![Complex64::default(); n],
            spec2: vec![Complex64::default(); n],
            pinv,
            scratch: vec![vec![Complex64::default(); scratch_len]; rayon::current_num_threads()],
            laplacian,
            audit: Audit::default(),
            work: [vec![0.0; n], vec![0.0; n]],
        })
    }

    /// The row of particle (0, f) of each line, `table[(f·np + dp)·band + d + w] = L((0,f), (dp, f+d))`,
    /// after checking that every row of the line is it shifted by p (translation invariance) and
    /// that it is even in dp (so the modes are real). Returns the table and the tolerance used.
    fn line_table(
        m: &nalgebra_sparse::CsrMatrix<f64>,
        coords: &dyn Fn(usize) -> (usize, usize),
        index: &dyn Fn(usize, usize) -> usize,
        [np, nf]: [usize; 2],
        w: usize,
    ) -> Result<(Vec<f64>, f64), SolveError> {
        let band = 2 * w + 1;
        let mut table = vec![0.0; nf * np * band];
        let mut scale = 0.0f64;
        for f in 0..nf {
            let row = m.row(index(0, f));
            for (&j, &v) in row.col_indices().iter().zip(row.values()) {
                let (pj, fj) = coords(j);
                table[(f * np + pj) * band + (fj + w - f)] = v;
                scale = scale.max(v.abs());
            }
        }
        let tol = 1e-12 * scale.max(f64::MIN_POSITIVE);
        for i in 0..np * nf {
            let (p, f) = coords(i);
            let row = m.row(i);
            let mut sum = 0.0;
            for (&j, &v) in row.col_indices().iter().zip(row.values()) {
                let (pj, fj) = coords(j);
                let dp = (pj + np - p) % np;
                let t = table[(f * np + dp) * band + (fj + w - f)];
                let mirrored = table[(f * np + (np - dp) % np) * band + (fj + w - f)];
                if (v - t).abs() > tol || (v - mirrored).abs() > tol {
                    return Err(SolveError::Unfit(format!(
                        "the operator is not translation- and mirror-invariant along the periodic axis (row {i})"
                    )));
                }
                sum += v.abs();
            }
            let expected: f64 = table[f * np * band..(f + 1) * np * band]
                .iter()
                .map(|v| v.abs())
                .sum();
            if (sum - expected).abs() > tol * band as f64 * np as f64 {
                return Err(SolveError::Unfit(format!(
                    "row {i} of the operator lacks entries its line's first row has"
                )));
            }
        }
        Ok((table, tol))
    }

    /// Each mode's band across the bounded axis, `L_m(f, f+d) = Σ_dp table(f, dp, d) cos(2π m dp / np)`.
    fn mode_bands(table: &[f64], [np, nf]: [usize; 2], w: usize, modes: usize) -> Vec<f64> {
        let band = 2 * w + 1;
        let mut lm = vec![0.0; modes * nf * band];
        lm.par_chunks_mut(nf * band)
            .enumerate()
            .for_each(|(mode, lm)| {
                let cos: Vec<f64> = (0..np)
                    .map(|dp| (2.0 * PI * (mode * dp) as f64 / np as f64).cos())
                    .collect();
                for f in 0..nf {
                    for dp in 0..np {
                        let t = &table[(f * np + dp) * band..(f * np + dp + 1) * band];
                        for (out, &v) in lm[f * band..(f + 1) * band].iter_mut().zip(t) {
                            *out += v * cos[dp];
                        }
                    }
                }
            });
        lm
    }

    /// The particle at periodic position p (x fastest) on line or layer f.
    fn indexer(&self) -> impl Fn(usize, usize) -> usize + Sync {
        let (axis, np, nf) = (self.periodic_axis, self.np, self.nf);
        move |p, f| if axis == 0 { p + np * f } else { f + nf * p }
    }

    /// The lower band of `L_m²` (half-bandwidth q = 2w) of one mode, from its band `lm`:
    /// `out[i·(q+1) + k] = L²(i, i − k)`.
    fn square_lower_band(lm: &[f64], nf: usize, w: usize, out: &mut [f64]) {
        let band = 2 * w + 1;
        let q = 2 * w;
        out.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..nf {
            // L²(i, j) = Σ_k L(i, k) L(k, j) with k = i + d − w, j = k + e − w.
            for d in 0..band {
                let Some(k) = (i + d).checked_sub(w).filter(|&k| k < nf) else {
                    continue;
                };
                let lik = lm[i * band + d];
                for e in 0..band {
                    let Some(j) = (k + e).checked_sub(w).filter(|&j| j < nf && j <= i) else {
                        continue;
                    };
                    out[i * (q + 1) + (i - j)] += lik * lm[k * band + e];
                }
            }
        }
    }

    /// Banded Cholesky factor of `I − a L_m + b L_m²` into `g`, laid out as `cholesky`'s.
    fn factorise_mode(
        lm: &[f64],
        lm2: &[f64],
        nf: usize,
        w: usize,
        (a, b): (f64, f64),
        g: &mut [f64],
    ) -> Result<(), SolveError> {
        let band = 2 * w + 1;
        let q = 2 * w;
        let entry = |i: usize, k: usize| {
            let l = if k <= w { lm[i * band + w - k] } else { 0.0 };
            let identity = if k == 0 { 1.0 } else { 0.0 };
            identity - a * l + b * lm2[i * (q + 1) + k]
        };
        Self::cholesky(nf, q, entry, g).map_err(|e| e.context("mode system "))
    }

    /// Solve `G_j G_jᵀ x_j = r_j` for complex right-hand sides and real banded factors (laid out
    /// as `cholesky`'s), for the modes side by side in `x` (`nf` values each) and `g`: in place,
    /// or with r read from `from` (laid out as `x`), which saves copying it in.
    /// A row needs the row before it, and that dependence, not the arithmetic, bounds one mode's
    /// loop; so each row is taken in every mode in turn (independent work to overlap), and each
    /// row's sum takes the older unknowns first and the one just found last.
    fn substitute(g: &[f64], q: usize, nf: usize, from: Option<&[Complex64]>, x: &mut [Complex64]) {
        let row = q + 1;
        let modes = x.len() / nf;
        for i in 0..nf {
            for j in 0..modes {
                let r = from.map_or(x[j * nf + i], |f| f[j * nf + i]);
                let x = &mut x[j * nf..(j + 1) * nf];
                let gi = &g[(j * nf + i) * row..(j * nf + i + 1) * row];
                let mut older = Complex64::default();
                for k in i.saturating_sub(q)..i.saturating_sub(1) {
                    older += x[k] * gi[i - k];
                }
                let newest = if i > 0 {
                    x[i - 1] * gi[1]
                } else {
                    Complex64::default()
                };
                x[i] = (r - older - newest) * gi[0];
            }
        }
        for i in (0..nf).rev() {
            let end = (i + q + 1).min(nf);
            for j in 0..modes {
                let x = &mut x[j * nf..(j + 1) * nf];
                let g = &g[j * nf * row..(j + 1) * nf * row];
                let mut older = Complex64::default();
                for k in ((i + 2).min(end)..end).rev() {
                    older += x[k] * g[k * row + (k - i)];
                }
                let newest = if i + 1 < nf {
                    x[i + 1] * g[(i + 1) * row + 1]
                } else {
                    Complex64::default()
                };
                x[i] = (x[i] - older - newest) * g[i * row];
            }
        }
    }

    /// Banded Cholesky factors of every `−L_m` (half-bandwidth w): the y-systems of the
    /// pseudo-inverse. Mode 0 is singular (its null vector the constants, L's row sums being
    /// zero) and is pinned: `−L_0 + σ e_p e_pᵀ` (p = nf/2, σ = −L_0(p, p)) is positive definite,
    /// and for a mean-free r its solution z has z_p = 0 and −L_0 z = r exactly (sum the rows:
    /// σ z_p = Σ r = 0). The other modes must be positive definite as they stand: a failed pivot
    /// is an error.
    fn factorise_minus_laplacian(
        lm: &[f64],
        nf: usize,
        w: usize,
        modes: usize,
    ) -> Result<Vec<f64>, SolveError> {
        let band = 2 * w + 1;
        let mut g = vec![0.0; modes * nf * (w + 1)];
        g.par_chunks_mut(nf * (w + 1))
            .enumerate()
            .map(|(mode, g)| {
                let l = &lm[mode * nf * band..(mode + 1) * nf * band];
                let pin = nf / 2;
                let sigma = if mode == 0 { -l[pin * band + w] } else { 0.0 };
                let entry = |i: usize, k: usize| {
                    let pinned = if k == 0 && i == pin { sigma } else { 0.0 };
                    pinned - l[i * band + w - k]
                };
                Self::cholesky(nf, w, entry, g)
                    .map_err(|e| e.context(&format!("−L of mode {mode}: ")))
            })
            .collect::<Result<(), SolveError>>()?;
        Ok(g)
    }

    /// Banded Cholesky factor, half-bandwidth q, of the SPD matrix with lower band
    /// `entry(i, k) = A(i, i − k)`, into `g[i·(q+1) + (i − j)] = G(i, j)` below the diagonal and
    /// `g[i·(q+1)] = 1 / G(i, i)` on it (the substitutions multiply instead of dividing).
    fn cholesky(
        nf: usize,
        q: usize,
        entry: impl Fn(usize, usize) -> f64,
        g: &mut [f64],
    ) -> Result<(), SolveError> {
        for j in 0..nf {
            for i in j..(j + q + 1).min(nf) {
                let mut s = entry(i, i - j);
                let gi = &g[i * (q + 1)..(i + 1) * (q + 1)];
                let gj = &g[j * (q + 1)..(j + 1) * (q + 1)];
                for k in i.saturating_sub(q)..j {
                    s -= gi[i - k] * gj[j - k];
                }
                if i == j {
                    if !(s > 0.0) {
                        return Err(SolveError::Breakdown(format!(
                            "not positive definite (pivot {s:.3e} at row {j})"
                        )));
                    }
                    g[j * (q + 1)] = 1.0 / s.sqrt();
                } else {
                    g[i * (q + 1) + (i - j)] = s * g[j * (q + 1)];
                }
            }
        }
        Ok(())
    }

    /// The transform of real `x` along the periodic axes into `spec`, mode-major. Lines (a
    /// strip) or layers (a film) are independent, so every pass runs over them in parallel; the
    /// arithmetic of each is the serial one.
    fn forward(&mut self, x: &[f64]) {
        let (np, nf) = (self.np, self.nf);
        let index = self.indexer();
        let Some(fy) = &self.fwd_y else {
            return self.forward_strip(x);
        };
        self.lines
            .par_chunks_mut(np)
            .enumerate()
            .for_each(|(f, line)| {
                for (p, v) in line.iter_mut().enumerate() {
                    *v = Complex64::new(x[index(p, f)], 0.0);
                }
            });
        transform_lines(&*self.fwd, &mut self.lines, np, &mut self.scratch);
        let [nx, ny] = self.plane;
        self.columns
            .par_chunks_mut(np)
            .zip(self.lines.par_chunks(np))
            .for_each(|(columns, plane)| {
                for (x, column) in columns.chunks_mut(ny).enumerate() {
                    for (y, v) in column.iter_mut().enumerate() {
                        *v = plane[y * nx + x];
                    }
                }
            });
        transform_lines(&**fy, &mut self.columns, np, &mut self.scratch);
        let columns = &self.columns;
        self.spec.par_chunks_mut(nf).enumerate().for_each(|(m, s)| {
            for (f, v) in s.iter_mut().enumerate() {
                *v = columns[f * np + m];
            }
        });
    }

    /// A strip's `forward`: lines f = 2h and 2h + 1 are real, so they share one complex
    /// transform as z = x_2h + i x_2h+1, and X_2h(m) = (Z(m) + Z(−m)*)/2, X_2h+1(m) =
    /// (Z(m) − Z(−m)*)/2i: half the transforms. Only the modes m ≤ np/2 are made.
    fn forward_strip(&mut self, x: &[f64]) {
        let (np, nf, modes) = (self.np, self.nf, self.modes);
        let index = self.indexer();
        let pairs = nf.div_ceil(2);
        let packed = &mut self.lines[..pairs * np];
        packed.par_chunks_mut(np).enumerate().for_each(|(h, line)| {
            let odd = 2 * h + 1 < nf;
            for (p, v) in line.iter_mut().enumerate() {
                let im = if odd { x[index(p, 2 * h + 1)] } else { 0.0 };
                *v = Complex64::new(x[index(p, 2 * h)], im);
            }
        });
        transform_lines(&*self.fwd, packed, np, &mut self.scratch);
        let packed = &self.lines[..pairs * np];
        let half_over_i = Complex64::new(0.0, -0.5);
        self.spec[..modes * nf]
            .par_chunks_mut(nf)
            .enumerate()
            .for_each(|(m, s)| {
                let mirror = (np - m) % np;
                for (h, pair) in s.chunks_mut(2).enumerate() {
                    let (z, zc) = (packed[h * np + m], packed[h * np + mirror].conj());
                    pair[0] = (z + zc) * 0.5;
                    if let Some(odd) = pair.get_mut(1) {
                        *odd = (z - zc) * half_over_i;
                    }
                }
            });
    }

    /// `y` from the modes in `spec2`: a strip's m ≤ np/2 (the others their conjugates, y being
    /// real), a film's all.
    fn inverse_from_spec2(&mut self, y: &mut [f64]) {
        let (np, nf) = (self.np, self.nf);
        let Some(iy) = &self.inv_y else {
            return self.inverse_strip(y);
        };
        let spec2 = &self.spec2;
        let [nx, ny] = self.plane;
        self.columns
            .par_chunks_mut(np)
            .enumerate()
            .for_each(|(f, layer)| {
                for (m, v) in layer.iter_mut().enumerate() {
                    *v = spec2[m * nf + f];
                }
            });
        transform_lines(&**iy, &mut self.columns, np, &mut self.scratch);
        self.lines
            .par_chunks_mut(np)
            .zip(self.columns.par_chunks(np))
            .for_each(|(plane, columns)| {
                for (x, column) in columns.chunks(ny).enumerate() {
                    for (y, v) in column.iter().enumerate() {
                        plane[y * nx + x] = *v;
                    }
                }
            });
        transform_lines(&*self.inv, &mut self.lines, np, &mut self.scratch);
        let scale = 1.0 / np as f64;
        // A film is x fastest in memory as in `lines`: write y layer by layer.
        y.par_chunks_mut(np)
            .zip(self.lines.par_chunks(np))
            .for_each(|(y, line)| {
                for (v, l) in y.iter_mut().zip(line) {
                    *v = l.re * scale;
                }
            });
    }

    /// A strip's inverse, two lines a transform as in `forward_strip`: Z(m) = Y_2h(m) +
    /// i Y_2h+1(m) transforms back to y_2h + i y_2h+1.
    fn inverse_strip(&mut self, y: &mut [f64]) {
        let (np, nf, modes) = (self.np, self.nf, self.modes);
        let pairs = nf.div_ceil(2);
        let spec2 = &self.spec2;
        let i = Complex64::new(0.0, 1.0);
        let packed = &mut self.lines[..pairs * np];
        packed.par_chunks_mut(np).enumerate().for_each(|(h, line)| {
            let (f, odd) = (2 * h, 2 * h + 1 < nf);
            for (m, v) in line.iter_mut().enumerate() {
                let (even, second) = if m < modes {
                    let s = &spec2[m * nf + f..];
                    (s[0], if odd { s[1] } else { Complex64::default() })
                } else {
                    let s = &spec2[(np - m) * nf + f..];
                    let second = if odd {
                        s[1].conj()
                    } else {
                        Complex64::default()
                    };
                    (s[0].conj(), second)
                };
                *v = even + i * second;
            }
        });
        transform_lines(&*self.inv, packed, np, &mut self.scratch);
        let scale = 1.0 / np as f64;
        let packed = &self.lines[..pairs * np];
        match self.periodic_axis {
            // x fastest in memory as in `lines`: write y two lines at a time.
            0 => y
                .par_chunks_mut(2 * np)
                .zip(packed.par_chunks(np))
                .for_each(|(y, line)| {
                    let (even, odd) = y.split_at_mut(np.min(y.len()));
                    for (p, l) in line.iter().enumerate() {
                        even[p] = l.re * scale;
                        if let Some(o) = odd.get_mut(p) {
                            *o = l.im * scale;
                        }
                    }
                }),
            _ => {
                let index = self.indexer();
                for (h, line) in packed.chunks(np).enumerate() {
                    for (p, l) in line.iter().enumerate() {
                        y[index(p, 2 * h)] = l.re * scale;
                        if 2 * h + 1 < nf {
                            y[index(p, 2 * h + 1)] = l.im * scale;
                        }
                    }
                }
            }
        }
    }

    /// `spec2 = m(L) spec` on the modes m ≤ np/2; false (spec2 unspecified) if `m` needs a
    /// factorisation that is not there.
    fn multiply(&mut self, multiplier: Multiplier) -> bool {
        let (nf, w, modes) = (self.nf, self.w, self.modes);
        let band = 2 * w + 1;
        let q = 2 * w;
        let pinv = match (multiplier, &self.pinv) {
            (Multiplier::PseudoInverse, None) => return false,
            (_, p) => p.as_deref(),
        };
        let factor = match multiplier {
            Multiplier::Solve | Multiplier::SolveMinusLaplacian => match self.factors.last() {
                Some(f) => Some(&f.1[..]),
                None => return false,
            },
            _ => None,
        };
        let lm = &self.lm;
        self.spec2[..modes * nf]
            .par_chunks_mut(SIDE_BY_SIDE * nf)
            .zip(self.spec[..modes * nf].par_chunks(SIDE_BY_SIDE * nf))
            .enumerate()
            .for_each(|(group, (ys, xs))| {
                let first = group * SIDE_BY_SIDE;
                for (j, (y, x)) in ys.chunks_mut(nf).zip(xs.chunks(nf)).enumerate() {
                    let m = first + j;
                    let l = &lm[m * nf * band..(m + 1) * nf * band];
                    match multiplier {
                        // Read by the substitution below.
                        Multiplier::Solve => {}
                        // y = −L_m x.
                        Multiplier::MinusLaplacian | Multiplier::SolveMinusLaplacian => {
                            for f in 0..nf {
                                let mut s = Complex64::default();
                                for d in f.saturating_sub(w)..(f + w + 1).min(nf) {
                                    s -= x[d] * l[f * band + w + d - f];
                                }
                                y[f] = s;
                            }
                        }
                        Multiplier::PseudoInverse => {
                            let g = pinv.expect("checked above");
                            let g = &g[m * nf * (w + 1)..(m + 1) * nf * (w + 1)];
                            y.copy_from_slice(x);
                            if m == 0 {
                                // Drop the part outside the range (round-off for a mean-free
                                // rhs), solve the pinned system, and return the mean-free
                                // solution.
                                let mean = y.iter().sum::<Complex64>() / nf as f64;
                                y.iter_mut().for_each(|v| *v -= mean);
                                Self::substitute(g, w, nf, None, y);
                                let mean = y.iter().sum::<Complex64>() / nf as f64;
                                y.iter_mut().for_each(|v| *v -= mean);
                            } else {
                                Self::substitute(g, w, nf, None, y);
                            }
                        }
                    }
                }
                if let Some(g) = factor {
                    let row = nf * (q + 1);
                    let count = ys.len() / nf;
                    let from = (multiplier == Multiplier::Solve).then_some(xs);
                    Self::substitute(&g[first * row..(first + count) * row], q, nf, from, ys);
                }
            });
        true
    }
}

impl LinearSolver for FourierBanded<'_> {
    fn prepare(&mut self, a: f64, b: f64) -> Result<(), SolveError> {
        if let Some(k) = self.factors.iter().position(|f| f.0 == (a, b)) {
            let hit = self.factors.remove(k);
            self.factors.push(hit);
            return Ok(());
        }
        let (nf, w, modes) = (self.nf, self.w, self.modes);
        let (band, q) = (2 * w + 1, 2 * w);
        let mut factor = if self.factors.len() == CACHED {
            self.factors.remove(0).1
        } else {
            vec![0.0; modes * nf * (q + 1)]
        };
        let (lm, lm2) = (&self.lm, &self.lm2);
        factor
            .par_chunks_mut(nf * (q + 1))
            .enumerate()
            .map(|(mode, g)| {
                let l = &lm[mode * nf * band..(mode + 1) * nf * band];
                let l2 = &lm2[mode * nf * (q + 1)..(mode + 1) * nf * (q + 1)];
                Self::factorise_mode(l, l2, nf, w, (a, b), g)
            })
            .collect::<Result<(), SolveError>>()?;
        self.factors.push(((a, b), factor));
        self.audit.prepared();
        Ok(())
    }

    fn solve(&mut self, rhs: &[f64], x: &mut [f64]) -> Result<SolveStats, SolveError> {
        if self.factors.is_empty() {
            return Err(SolveError::Misuse("solve before prepare".into()));
        }
        self.forward(rhs);
        let multiplied = self.multiply(Multiplier::Solve);
        debug_assert!(multiplied, "a factorisation is there");
        self.inverse_from_spec2(x);
        let ab = self.factors.last().expect("checked above").0;
        self.audit
            .stats(self.laplacian, ab, rhs, x, &mut self.work, "Fourier-banded")
    }

    fn name(&self) -> &'static str {
        "fourier-banded"
    }

    /// `y = (−L)⁺ rhs`, mode by mode: `−L_m` is positive definite for m ≠ 0 and mode 0 is solved
    /// pinned and made mean-free. L is symmetric here (`new` checks it), so its range is the
    /// mean-free vectors and V is uniform: mean-free is V-mean-free.
    fn pseudo_inverse(&mut self, rhs: &[f64], x: &mut [f64]) -> bool {
        if self.pinv.is_none() {
            return false;
        }
        self.forward(rhs);
        let done = self.multiply(Multiplier::PseudoInverse);
        self.inverse_from_spec2(x);
        done
    }

    fn apply_pair(
        &mut self,
        x: &[f64],
        (m1, y1): (Multiplier, &mut [f64]),
        second: Option<(Multiplier, &mut [f64])>,
    ) -> bool {
        let usable = |m: Multiplier| match m {
            Multiplier::PseudoInverse => self.pinv.is_some(),
            Multiplier::Solve | Multiplier::SolveMinusLaplacian => !self.factors.is_empty(),
            Multiplier::MinusLaplacian => true,
        };
        if !usable(m1) || !second.as_ref().is_none_or(|(m2, _)| usable(*m2)) {
            return false;
        }
        self.forward(x);
        if let Some((m2, y2)) = second {
            self.multiply(m2);
            self.inverse_from_spec2(y2);
        }
        self.multiply(m1);
        self.inverse_from_spec2(y1);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Boundary, Lattice};
    use crate::kernel::{Kernel, QuinticSpline};
    use crate::linsolve::sparse::Direct;
    use crate::neighbors;
    use crate::operators::{assemble_laplacian, shepard_density};

    fn operator(counts: [usize; 2], boundary: [Boundary; 2], support: f64) -> Laplacian {
        let lat = Lattice::new(counts.to_vec(), 1.0, boundary.to_vec());
        let k = QuinticSpline::with_support(support, 2);
        let pos = lat.positions();
        let nl = neighbors::search(&lat, &pos, k.support_radius());
        let v = vec![1.0; lat.len()];
        let rho = shepard_density(&nl, &k, &v, &v);
        let vol: Vec<f64> = rho.iter().map(|r| 1.0 / r).collect();
        Laplacian::new(assemble_laplacian(&nl, &k, &vol, None), None)
    }

    #[test]
    fn matches_the_sparse_cholesky_on_a_periodic_free_strip() {
        for (counts, boundary, support) in [
            ([24, 30], [Boundary::Periodic, Boundary::FreeSurface], 3.1),
            ([31, 20], [Boundary::FreeSurface, Boundary::Periodic], 3.1),
            ([25, 30], [Boundary::Periodic, Boundary::FreeSurface], 3.1),
            ([40, 36], [Boundary::Periodic, Boundary::FreeSurface], 9.3),
        ] {
            let l = operator(counts, boundary, support);
            let axis = boundary
                .iter()
                .position(|b| *b == Boundary::Periodic)
                .unwrap();
            let mut fb = FourierBanded::new(&l, counts, axis).unwrap();
            let mut direct = Direct::new(l.matrix()).unwrap();
            let n = l.len();
            let rhs: Vec<f64> = (0..n)
                .map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.5)
                .collect();
            for (a, b) in [
                (0.0, 0.0),
                (0.3, 1.7),
                (27.5 * 0.1, 2.0 * 0.1),
                (2750.0, 200.0),
            ] {
                fb.prepare(a, b).unwrap();
                direct.prepare(a, b).unwrap();
                let (mut x1, mut x2) = (vec![0.0; n], vec![0.0; n]);
                let s = fb.solve(&rhs, &mut x1).unwrap();
                assert!(
                    s.residual < 1e-12,
                    "{counts:?} ({a}, {b}): residual {}",
                    s.residual
                );
                direct.solve(&rhs, &mut x2).unwrap();
                let diff = x1
                    .iter()
                    .zip(&x2)
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max);
                let size = x2.iter().map(|v| v.abs()).fold(0.0, f64::max);
                assert!(
                    diff < 1e-10 * size,
                    "{counts:?} ({a}, {b}): differs by {diff}"
                );
            }
        }
    }

    #[test]
    fn refuses_an_operator_that_is_not_translation_invariant() {
        let counts = [24, 30];
        let l = operator(counts, [Boundary::FreeSurface, Boundary::FreeSurface], 3.1);
        assert!(FourierBanded::new(&l, counts, 0).is_err());
        assert!(FourierBanded::new(&l, counts, 1).is_err());
    }
}
