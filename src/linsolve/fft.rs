//! Exact solver for a fully periodic uniform lattice, 2D or 3D: there the Laplacian is
//! circulant, so `I − a L + b L²` is diagonal in Fourier space with eigenvalues
//! `1 − a λ(k) + b λ(k)²`.
//!
//! Fields are real, so their spectra are Hermitian: only kx = 0..=nx/2 is kept (a real-to-complex
//! transform along x, then complex transforms along y, and in 3D along z, of those nx/2 + 1
//! columns), about half the work of the full complex transform. A 2D lattice is the 3D one with
//! nz = 1 and no z pass, so its arithmetic is that of the 2D solver this one grew from.

use super::{transform_lines, Audit, LinearSolver, Mat2, Multiplier, SolveError, SolveStats};
use crate::operators::{Laplacian, Stencil};
use rayon::prelude::*;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::f64::consts::PI;
use std::sync::Arc;

pub struct FftSolver<'a> {
    nx: usize,
    ny: usize,
    /// 1 on a 2D lattice.
    nz: usize,
    /// nx/2 + 1: the kx kept of a real field's spectrum.
    half: usize,
    /// λ(k) in the transposed spectral layout (index (ix·ny + iy)·nz + iz, ix < `half`).
    lambda: Vec<f64>,
    /// 1 / (1 − a λ + b λ²), same layout.
    inverse: Vec<f64>,
    /// |λ| at or below which a mode counts as the null space of L.
    pinv_floor: f64,
    coefficients: (f64, f64),
    /// The inverse of `I − λ A + λ² B` per mode (row-major 2×2) of the coupled system, and (A, B).
    coupled: Vec<[f64; 4]>,
    coupled_coefficients: Option<(Mat2, Mat2)>,
    fwd_x: Arc<dyn RealToComplex<f64>>,
    inv_x: Arc<dyn ComplexToReal<f64>>,
    fwd_y: Arc<dyn Fft<f64>>,
    inv_y: Arc<dyn Fft<f64>>,
    /// The z pass (3D only).
    z: Option<[Arc<dyn Fft<f64>>; 2]>,
    /// One row of real values per worker (the real transforms use their input as scratch).
    row: Vec<Vec<f64>>,
    /// Rows of half spectra (nz·ny × half), and scratch for the z pass.
    buf: Vec<Complex64>,
    /// The spectrum, transposed (half × ny × nz, z fastest), and a second one for `apply_pair`.
    tbuf: Vec<Complex64>,
    tbuf2: Vec<Complex64>,
    /// FFT scratch, one per worker: one in 2D, where the lattices are small and the transforms
    /// serial; one per rayon thread in 3D, where every pass runs over lines in parallel.
    scratch: Vec<Vec<Complex64>>,
    /// Residual checks through the operator, on a sample of the prepared systems.
    laplacian: &'a Laplacian,
    audit: Audit,
    work: [Vec<f64>; 2],
}

impl<'a> FftSolver<'a> {
    /// `counts` and `spacing` of the 2D periodic lattice whose operator is `laplacian` with
    /// interior `stencil`.
    pub fn new(
        laplacian: &'a Laplacian,
        stencil: &Stencil,
        counts: [usize; 2],
        spacing: f64,
    ) -> Self {
        Self::lattice(laplacian, stencil, &counts, spacing)
    }

    /// The same on a periodic lattice of `counts.len()` = 2 or 3 dimensions.
    pub fn lattice(
        laplacian: &'a Laplacian,
        stencil: &Stencil,
        counts: &[usize],
        spacing: f64,
    ) -> Self {
        assert!(
            matches!(counts.len(), 2 | 3),
            "the FFT solver is built for 2D and 3D lattices, not {}D",
            counts.len()
        );
        let (nx, ny) = (counts[0], counts[1]);
        let nz = counts.get(2).copied().unwrap_or(1);
        let half = nx / 2 + 1;
        let mut real = RealFftPlanner::new();
        let (fwd_x, inv_x) = (real.plan_fft_forward(nx), real.plan_fft_inverse(nx));
        let mut planner = FftPlanner::new();
        let (fwd_y, inv_y) = (planner.plan_fft_forward(ny), planner.plan_fft_inverse(ny));
        let z = (counts.len() == 3)
            .then(|| [planner.plan_fft_forward(nz), planner.plan_fft_inverse(nz)]);
        let len = half * ny * nz;
        let mut lambda = vec![0.0; len];
        for ix in 0..half {
            for iy in 0..ny {
                for iz in 0..nz {
                    let kx = 2.0 * PI * ix as f64 / (nx as f64 * spacing);
                    let ky = 2.0 * PI * iy as f64 / (ny as f64 * spacing);
                    let kz = if z.is_some() {
                        2.0 * PI * iz as f64 / (nz as f64 * spacing)
                    } else {
                        0.0
                    };
                    lambda[(ix * ny + iy) * nz + iz] = stencil.symbol([kx, ky, kz]);
                }
            }
        }
        let scratch_len = [fwd_x.get_scratch_len(), inv_x.get_scratch_len()]
            .into_iter()
            .chain([&fwd_y, &inv_y].map(|f| f.get_inplace_scratch_len()))
            .chain(z.iter().flatten().map(|f| f.get_inplace_scratch_len()))
            .max()
            .unwrap_or(0);
        let n = nx * ny * nz;
        let spectrum = || vec![Complex64::default(); len];
        let workers = if z.is_some() {
            rayon::current_num_threads()
        } else {
            1
        };
        FftSolver {
            nx,
            ny,
            nz,
            half,
            inverse: vec![1.0; len],
            pinv_floor: 1e-12 * lambda.iter().fold(0.0f64, |m, l| m.max(l.abs())),
            lambda,
            coefficients: (0.0, 0.0),
            coupled: vec![[0.0; 4]; len],
            coupled_coefficients: None,
            fwd_x,
            inv_x,
            fwd_y,
            inv_y,
            z,
            row: vec![vec![0.0; nx]; workers],
            buf: spectrum(),
            tbuf: spectrum(),
            tbuf2: spectrum(),
            scratch: vec![vec![Complex64::default(); scratch_len]; workers],
            laplacian,
            audit: Audit::default(),
            work: [vec![0.0; n], vec![0.0; n]],
        }
    }
}

/// `dst` = `src` (row-major, `rows` × `cols`) transposed; a copy, so the parallel order (by
/// destination row) gives the serial result.
fn transpose(src: &[Complex64], dst: &mut [Complex64], rows: usize, cols: usize, parallel: bool) {
    if parallel {
        dst.par_chunks_mut(rows).enumerate().for_each(|(k, d)| {
            for (r, v) in d.iter_mut().enumerate() {
                *v = src[r * cols + k];
            }
        });
        return;
    }
    for r in 0..rows {
        for (k, v) in src[r * cols..(r + 1) * cols].iter().enumerate() {
            dst[k * rows + r] = *v;
        }
    }
}

/// Every consecutive `rows` × `cols` block of `src` transposed into the same place of `dst`.
fn transpose_blocks(
    src: &[Complex64],
    dst: &mut [Complex64],
    rows: usize,
    cols: usize,
    parallel: bool,
) {
    let size = rows * cols;
    if parallel {
        src.par_chunks_exact(size)
            .zip(dst.par_chunks_exact_mut(size))
            .for_each(|(s, d)| transpose(s, d, rows, cols, false));
    } else {
        for (s, d) in src.chunks_exact(size).zip(dst.chunks_exact_mut(size)) {
            transpose(s, d, rows, cols, false);
        }
    }
}

impl LinearSolver for FftSolver<'_> {
    fn prepare(&mut self, a: f64, b: f64) -> Result<(), SolveError> {
        if (a, b) != self.coefficients {
            for (inv, &l) in self.inverse.iter_mut().zip(&self.lambda) {
                *inv = 1.0 / (1.0 - a * l + b * l * l);
            }
            self.coefficients = (a, b);
            self.audit.prepared();
        }
        Ok(())
    }

    fn solve(&mut self, rhs: &[f64], x: &mut [f64]) -> Result<SolveStats, SolveError> {
        self.spectral(rhs, x, false);
        let ab = self.coefficients;
        self.audit
            .stats(self.laplacian, ab, rhs, x, &mut self.work, "FFT")
    }

    fn pseudo_inverse(&mut self, rhs: &[f64], x: &mut [f64]) -> bool {
        self.spectral(rhs, x, true);
        true
    }

    fn prepare_coupled(&mut self, a: Mat2, b: Mat2) -> bool {
        if self.coupled_coefficients == Some((a, b)) {
            return true;
        }
        for (inv, &l) in self.coupled.iter_mut().zip(&self.lambda) {
            let m = [
                1.0 - l * a[0][0] + l * l * b[0][0],
                -l * a[0][1] + l * l * b[0][1],
                -l * a[1][0] + l * l * b[1][0],
                1.0 - l * a[1][1] + l * l * b[1][1],
            ];
            let det = m[0] * m[3] - m[1] * m[2];
            let size = m.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            // A mode near singular (or a non-finite entry) would amplify round-off: not this way.
            if !(det.abs() > 1e-8 * size * size) {
                self.coupled_coefficients = None;
                return false;
            }
            *inv = [m[3] / det, -m[1] / det, -m[2] / det, m[0] / det];
        }
        self.coupled_coefficients = Some((a, b));
        true
    }

    fn solve_coupled(&mut self, rhs: &[f64], x: &mut [f64]) -> Result<(), SolveError> {
        if self.coupled_coefficients.is_none() {
            return Err(SolveError::Misuse(
                "the FFT solver's coupled system is not prepared".into(),
            ));
        }
        let n = self.nx * self.ny * self.nz;
        let scale = 1.0 / n as f64;
        self.forward(&rhs[..n]);
        std::mem::swap(&mut self.tbuf, &mut self.tbuf2);
        self.forward(&rhs[n..]);
        for (j, inv) in self.coupled.iter().enumerate() {
            let (p, q) = (self.tbuf2[j], self.tbuf[j]);
            self.tbuf2[j] = (p * inv[0] + q * inv[1]) * scale;
            self.tbuf[j] = (p * inv[2] + q * inv[3]) * scale;
        }
        let (xp, xn) = x.split_at_mut(n);
        self.inverse_into(xn);
        std::mem::swap(&mut self.tbuf, &mut self.tbuf2);
        self.inverse_into(xp);
        Ok(())
    }

    /// Both images from one forward transform and one inverse each.
    fn apply_pair(
        &mut self,
        x: &[f64],
        (m1, y1): (Multiplier, &mut [f64]),
        second: Option<(Multiplier, &mut [f64])>,
    ) -> bool {
        self.forward(x);
        let scale = 1.0 / (self.nx * self.ny * self.nz) as f64;
        if let Some((m2, y2)) = second {
            for j in 0..self.tbuf.len() {
                self.tbuf2[j] = self.tbuf[j] * self.multiplier(m2, j, scale);
            }
            std::mem::swap(&mut self.tbuf, &mut self.tbuf2);
            self.inverse_into(y2);
            std::mem::swap(&mut self.tbuf, &mut self.tbuf2);
        }
        for j in 0..self.tbuf.len() {
            let m = self.multiplier(m1, j, scale);
            self.tbuf[j] *= m;
        }
        self.inverse_into(y1);
        true
    }

    fn name(&self) -> &'static str {
        "fft"
    }
}

impl FftSolver<'_> {
    /// `x = (I − a L + b L²)⁻¹ rhs`, or `x = (−L)⁺ rhs` (the zero mode dropped) when `pinv`.
    fn spectral(&mut self, rhs: &[f64], x: &mut [f64], pinv: bool) {
        self.forward(rhs);
        let scale = 1.0 / (self.nx * self.ny * self.nz) as f64;
        if pinv {
            let floor = self.pinv_floor;
            for (v, &l) in self.tbuf.iter_mut().zip(&self.lambda) {
                *v *= if l.abs() > floor { -scale / l } else { 0.0 };
            }
        } else {
            for (v, &inv) in self.tbuf.iter_mut().zip(&self.inverse) {
                *v *= inv * scale;
            }
        }
        self.inverse_into(x);
    }

    /// The half spectrum of a real `rhs` into `tbuf` (transposed layout), unnormalised.
    fn forward(&mut self, rhs: &[f64]) {
        let (nx, ny, nz, half) = (self.nx, self.ny, self.nz, self.half);
        let fwd_x = &*self.fwd_x;
        let rows = |(r, out, row, scratch): (
            &[f64],
            &mut [Complex64],
            &mut Vec<f64>,
            &mut Vec<Complex64>,
        )| {
            for (r, o) in r.chunks_exact(nx).zip(out.chunks_exact_mut(half)) {
                row.copy_from_slice(r);
                fwd_x
                    .process_with_scratch(row, o, scratch)
                    .expect("FFT buffers sized at construction");
            }
        };
        let share = (ny * nz).div_ceil(self.scratch.len());
        if self.scratch.len() == 1 {
            rows((
                rhs,
                &mut self.buf[..],
                &mut self.row[0],
                &mut self.scratch[0],
            ));
        } else {
            rhs.par_chunks(share * nx)
                .zip(self.buf.par_chunks_mut(share * half))
                .zip(self.row.par_iter_mut().zip(self.scratch.par_iter_mut()))
                .for_each(|((r, o), (row, s))| rows((r, o, row, s)));
        }
        // [iz][iy][ix] → [ix][iz][iy]: y contiguous.
        let parallel = self.scratch.len() > 1;
        transpose(&self.buf, &mut self.tbuf, ny * nz, half, parallel);
        transform_lines(&*self.fwd_y, &mut self.tbuf, ny, &mut self.scratch);
        if let Some([fwd_z, _]) = &self.z {
            // [ix][iz][iy] → [ix][iy][iz]: z contiguous.
            transpose_blocks(&self.tbuf, &mut self.buf, nz, ny, parallel);
            transform_lines(&**fwd_z, &mut self.buf, nz, &mut self.scratch);
            std::mem::swap(&mut self.buf, &mut self.tbuf);
        }
    }

    /// The real field whose half spectrum is `tbuf` (destroyed) into `out`.
    fn inverse_into(&mut self, out: &mut [f64]) {
        let (nx, ny, nz, half) = (self.nx, self.ny, self.nz, self.half);
        let parallel = self.scratch.len() > 1;
        if let Some([_, inv_z]) = &self.z {
            transform_lines(&**inv_z, &mut self.tbuf, nz, &mut self.scratch);
            transpose_blocks(&self.tbuf, &mut self.buf, ny, nz, parallel);
            std::mem::swap(&mut self.buf, &mut self.tbuf);
        }
        transform_lines(&*self.inv_y, &mut self.tbuf, ny, &mut self.scratch);
        transpose(&self.tbuf, &mut self.buf, half, ny * nz, parallel);
        let inv_x = &*self.inv_x;
        let rows =
            |(spectra, out, scratch): (&mut [Complex64], &mut [f64], &mut Vec<Complex64>)| {
                for (spectrum, o) in spectra.chunks_exact_mut(half).zip(out.chunks_exact_mut(nx)) {
                    // kx = 0 (and nx/2) of a real row are real; drop the round-off the y (and z)
                    // passes left there.
                    spectrum[0].im = 0.0;
                    if nx % 2 == 0 {
                        spectrum[half - 1].im = 0.0;
                    }
                    inv_x
                        .process_with_scratch(spectrum, o, scratch)
                        .expect("FFT buffers sized at construction");
                }
            };
        let share = (ny * nz).div_ceil(self.scratch.len());
        if parallel {
            self.buf
                .par_chunks_mut(share * half)
                .zip(out.par_chunks_mut(share * nx))
                .zip(self.scratch.par_iter_mut())
                .for_each(|((b, o), s)| rows((b, o, s)));
        } else {
            rows((&mut self.buf[..], out, &mut self.scratch[0]));
        }
    }

    /// The multiplier of `m` at spectral index `j`, normalisation included.
    fn multiplier(&self, m: Multiplier, j: usize, scale: f64) -> f64 {
        let l = self.lambda[j];
        match m {
            Multiplier::PseudoInverse if l.abs() > self.pinv_floor => -scale / l,
            Multiplier::PseudoInverse => 0.0,
            Multiplier::MinusLaplacian => -l * scale,
            Multiplier::Solve => self.inverse[j] * scale,
            Multiplier::SolveMinusLaplacian => -l * self.inverse[j] * scale,
        }
    }
}
