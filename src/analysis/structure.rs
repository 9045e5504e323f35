//! Structure factor of a phase field on the particle lattice, in 2D or 3D.
//!
//! The characteristic domain size of spinodal decomposition is conventionally read off the structure
//! factor, whose first moment is robust to noise and whose peak tracks the dominant wavelength.
//! The radial average is over rings in 2D and spherical shells in 3D, of one width: the pattern
//! is isotropic, so S depends on |k| alone and the shell average is its estimate.
//!
//! The field is always treated as periodic (a plain DFT along every axis): on a non-periodic axis
//! the jump across the implied seam leaks some power to high k, which biases `k_mean` upward
//! slightly; the peak is less affected.

use rustfft::{num_complex::Complex, FftPlanner};
use std::f64::consts::PI;

/// Characteristic wavenumbers and lengths of a pattern (lengths are `2π/k`).
///
/// A field without fluctuations has no length scale: then both `k` are `0.0` and both lengths
/// `f64::INFINITY`, which keeps plots and log-log coarsening fits NaN-free.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StructureFactor {
    /// First moment `Σ|k| S(k) / Σ S(k)` over all modes `k != 0` (not over radial bins).
    pub k_mean: f64,
    pub length_mean: f64,
    /// Centre of the radial bin (ring or shell) with the largest average `S`.
    pub k_peak: f64,
    pub length_peak: f64,
}

/// Characteristic lengths from the structure factor of `c - mean(c)` on a lattice of `counts`
/// (one, two or three axes; index `i0 + n0·(i1 + n1·i2)`).
pub fn structure_factor(c: &[f64], counts: &[usize], spacing: f64) -> StructureFactor {
    let modes = power_spectrum(c, counts, spacing);
    let (mut sk, mut s) = (0.0, 0.0);
    for &(k, p) in &modes {
        sk += k * p;
        s += p;
    }
    let k_mean = if s > 0.0 { sk / s } else { 0.0 };

    let bins = bin_radially(&modes, counts, spacing);
    let mut k_peak = 0.0;
    let mut s_peak = 0.0;
    for &(k, p) in &bins {
        // Strict `>`: ties go to the longer wavelength, and an all-zero spectrum leaves k_peak = 0.
        if p > s_peak {
            s_peak = p;
            k_peak = k;
        }
    }
    let length = |k: f64| if k > 0.0 { 2.0 * PI / k } else { f64::INFINITY };
    StructureFactor {
        k_mean,
        length_mean: length(k_mean),
        k_peak,
        length_peak: length(k_peak),
    }
}

/// Radially binned `S(k)` as `(k_centre, mean S in the bin)`, ascending in k, `k = 0` excluded.
///
/// Bins (rings in 2D, spherical shells in 3D) have width `2π/(max(n)·spacing)`, the finest
/// wavenumber step, and are centred on its multiples. Bins containing no lattice mode are omitted
/// rather than reported as 0 or NaN. Normalisation: `S(k) = |ĉ(k)|² / N`, so
/// `Σ_k S = Σ_x (c - mean)²`.
#[cfg(test)]
pub(crate) fn radial_structure_factor(
    c: &[f64],
    counts: &[usize],
    spacing: f64,
) -> Vec<(f64, f64)> {
    bin_radially(&power_spectrum(c, counts, spacing), counts, spacing)
}

/// `counts` padded to three axes with 1s.
fn three(counts: &[usize]) -> [usize; 3] {
    assert!((1..=3).contains(&counts.len()), "1 to 3 axes");
    let mut n = [1; 3];
    n[..counts.len()].copy_from_slice(counts);
    n
}

/// `(|k|, S(k))` for every mode except `k = 0`, in the order mode 0 slowest (then 1, then 2).
fn power_spectrum(c: &[f64], counts: &[usize], spacing: f64) -> Vec<(f64, f64)> {
    let [nx, ny, nz] = three(counts);
    let n = nx * ny * nz;
    assert_eq!(c.len(), n, "field length must be the lattice's");
    if n == 0 {
        return Vec::new();
    }
    let mean = c.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = c.iter().map(|&v| Complex::new(v - mean, 0.0)).collect();

    // Axis 0 in place (contiguous rows); the other axes line by line through one scratch line.
    let mut planner = FftPlanner::<f64>::new();
    planner.plan_fft_forward(nx).process(&mut buf);
    let mut line = vec![Complex::new(0.0, 0.0); ny.max(nz)];
    let mut stride = nx;
    for len in [ny, nz] {
        if len > 1 {
            let fft = planner.plan_fft_forward(len);
            let mut scratch = vec![Complex::new(0.0, 0.0); fft.get_inplace_scratch_len()];
            let block = stride * len;
            for outer in 0..n / block {
                for inner in 0..stride {
                    let base = inner + outer * block;
                    for (m, z) in line[..len].iter_mut().enumerate() {
                        *z = buf[base + m * stride];
                    }
                    fft.process_with_scratch(&mut line[..len], &mut scratch);
                    for (m, z) in line[..len].iter().enumerate() {
                        buf[base + m * stride] = *z;
                    }
                }
            }
        }
        stride *= len;
    }

    // A constant field leaves only rounding noise (its inexact mean lands in k = 0, index 0, but the FFT
    // still smears ulps elsewhere); treating that as structure would give an arbitrary length, so power
    // at the rounding level of the field counts as no fluctuation at all.
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let noise = n as f64 * (16.0 * f64::EPSILON * scale).powi(2);
    let index = |mx: usize, my: usize, mz: usize| mx + nx * (my + ny * mz);
    let mut total = 0.0;
    for mx in 0..nx {
        for my in 0..ny {
            for mz in 0..nz {
                if mx + my + mz > 0 {
                    total += buf[index(mx, my, mz)].norm_sqr();
                }
            }
        }
    }
    let silent = total / n as f64 <= noise;

    let unit = |m: usize, len: usize| fold(m, len) as f64 * 2.0 * PI / (len as f64 * spacing);
    let mut out = Vec::with_capacity(n - 1);
    for mx in 0..nx {
        let kx = unit(mx, nx);
        for my in 0..ny {
            let ky = unit(my, ny);
            for mz in 0..nz {
                if mx + my + mz == 0 {
                    continue;
                }
                let kz = unit(mz, nz);
                let s = if silent {
                    0.0
                } else {
                    buf[index(mx, my, mz)].norm_sqr() / n as f64
                };
                // hypot(|k_xy|, 0) is |k_xy| exactly: a 2D lattice gets the 2D |k| bit for bit.
                out.push((kx.hypot(ky).hypot(kz), s));
            }
        }
    }
    out
}

/// DFT index to signed mode number in `[-n/2, n/2)`.
fn fold(m: usize, n: usize) -> i64 {
    if 2 * m < n {
        m as i64
    } else {
        m as i64 - n as i64
    }
}

fn bin_radially(modes: &[(f64, f64)], counts: &[usize], spacing: f64) -> Vec<(f64, f64)> {
    if modes.is_empty() {
        return Vec::new();
    }
    let longest = counts.iter().copied().max().unwrap_or(1);
    let dk = 2.0 * PI / (longest as f64 * spacing);
    let bin = |k: f64| (k / dk).round() as usize;
    let nbins = modes.iter().map(|&(k, _)| bin(k)).max().unwrap_or(0) + 1;
    let mut sum = vec![0.0; nbins];
    let mut count = vec![0usize; nbins];
    for &(k, s) in modes {
        let b = bin(k);
        sum[b] += s;
        count[b] += 1;
    }
    // Bin 0 holds only |k| < dk/2, i.e. nothing once k = 0 is dropped; skip it and empty bins.
    (1..nbins)
        .filter(|&b| count[b] > 0)
        .map(|b| (b as f64 * dk, sum[b] / count[b] as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Field of sum_j a_j cos(2π (mx_j x/Lx + my_j y/Ly) + φ_j), x at particle positions.
    fn modes(nx: usize, ny: usize, spacing: f64, list: &[(f64, i64, i64, f64)]) -> Vec<f64> {
        let (lx, ly) = (nx as f64 * spacing, ny as f64 * spacing);
        let mut c = vec![0.0; nx * ny];
        for iy in 0..ny {
            let y = (iy as f64 + 0.5) * spacing;
            for ix in 0..nx {
                let x = (ix as f64 + 0.5) * spacing;
                c[ix + nx * iy] = 0.3
                    + list
                        .iter()
                        .map(|&(a, mx, my, ph)| {
                            a * (2.0 * PI * (mx as f64 * x / lx + my as f64 * y / ly) + ph).cos()
                        })
                        .sum::<f64>();
            }
        }
        c
    }

    #[test]
    fn single_mode() {
        let c = modes(100, 100, 1.0, &[(1.0, 5, 0, 0.0)]);
        let sf = structure_factor(&c, &[100, 100], 1.0);
        let k = 2.0 * PI * 5.0 / 100.0;
        println!("{sf:?}");
        assert!((sf.k_mean - k).abs() < 1e-12, "{sf:?}");
        assert!((sf.k_peak - k).abs() < 1e-12, "{sf:?}");
        assert!((sf.length_mean - 20.0).abs() < 1e-9);
        assert!((sf.length_peak - 20.0).abs() < 1e-9);
    }

    #[test]
    fn diagonal_mode_and_spacing() {
        // (3,4) has |m| = 5 exactly; spacing 0.5 halves all lengths.
        let c = modes(100, 100, 0.5, &[(0.2, 3, 4, 0.7)]);
        let sf = structure_factor(&c, &[100, 100], 0.5);
        assert!((sf.k_mean - 2.0 * PI * 5.0 / 50.0).abs() < 1e-12, "{sf:?}");
        assert!((sf.length_mean - 10.0).abs() < 1e-9);
        assert!((sf.length_peak - 10.0).abs() < 1e-9);
    }

    #[test]
    fn two_modes_amplitude_weighted() {
        // S ∝ a², so <m> = (1·3 + 0.25·8)/1.25 = 4 → length 25; the peak stays on the strong mode.
        let c = modes(100, 100, 1.0, &[(1.0, 3, 0, 0.0), (0.5, 0, 8, 1.1)]);
        let sf = structure_factor(&c, &[100, 100], 1.0);
        assert!((sf.k_mean - 2.0 * PI * 4.0 / 100.0).abs() < 1e-12, "{sf:?}");
        assert!((sf.length_mean - 25.0).abs() < 1e-9);
        assert!((sf.k_peak - 2.0 * PI * 3.0 / 100.0).abs() < 1e-12, "{sf:?}");
    }

    #[test]
    fn constant_field_has_no_length() {
        for v in [0.0, 0.1, -0.37, 1.0] {
            let c = vec![v; 100 * 100];
            let sf = structure_factor(&c, &[100, 100], 1.0);
            assert_eq!(sf.k_mean, 0.0, "{v}: {sf:?}");
            assert_eq!(sf.k_peak, 0.0);
            assert_eq!(sf.length_mean, f64::INFINITY);
            assert_eq!(sf.length_peak, f64::INFINITY);
            assert!(radial_structure_factor(&c, &[100, 100], 1.0)
                .iter()
                .all(|&(k, s)| k > 0.0 && s == 0.0));
        }
    }

    #[test]
    fn non_square_lattice() {
        // 64×128: x mode 4 → k = 2π·4/64 = 8 bins; y mode 6 → k = 2π·6/128 = 6 bins.
        let (nx, ny) = (64, 128);
        let dk = 2.0 * PI / 128.0;
        let sf = structure_factor(&modes(nx, ny, 1.0, &[(1.0, 4, 0, 0.3)]), &[nx, ny], 1.0);
        assert!((sf.k_mean - 8.0 * dk).abs() < 1e-12, "{sf:?}");
        assert!((sf.k_peak - 8.0 * dk).abs() < 1e-12, "{sf:?}");
        assert!((sf.length_mean - 16.0).abs() < 1e-9);
        let sf = structure_factor(&modes(nx, ny, 1.0, &[(1.0, 0, 6, 0.3)]), &[nx, ny], 1.0);
        assert!((sf.k_mean - 6.0 * dk).abs() < 1e-12, "{sf:?}");
        assert!((sf.k_peak - 6.0 * dk).abs() < 1e-12, "{sf:?}");
        assert!((sf.length_peak - 128.0 / 6.0).abs() < 1e-9);
        // Swapped orientation must agree (catches nx/ny mix-ups in the transpose).
        let c = modes(ny, nx, 1.0, &[(1.0, 0, 4, 0.3)]);
        let sf2 = structure_factor(&c, &[ny, nx], 1.0);
        assert!((sf2.k_mean - 8.0 * dk).abs() < 1e-12, "{sf2:?}");
    }

    #[test]
    fn radial_bins_and_parseval() {
        let (nx, ny) = (48, 40);
        let c = modes(
            nx,
            ny,
            1.0,
            &[(0.4, 5, 2, 0.0), (0.1, -7, 9, 2.0), (0.05, 20, 19, 0.5)],
        );
        let mean = c.iter().sum::<f64>() / c.len() as f64;
        let var: f64 = c.iter().map(|v| (v - mean).powi(2)).sum();
        let total: f64 = power_spectrum(&c, &[nx, ny], 1.0).iter().map(|m| m.1).sum();
        assert!((total - var).abs() < 1e-10 * var, "{total} vs {var}");

        let bins = radial_structure_factor(&c, &[nx, ny], 1.0);
        let dk = 2.0 * PI / 48.0;
        assert!(bins.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(bins
            .iter()
            .all(|&(k, s)| k > 0.0 && s.is_finite() && s >= 0.0));
        assert!((bins[0].0 - dk).abs() < 1e-15);
        for &(k, _) in &bins {
            let b = k / dk;
            assert!((b - b.round()).abs() < 1e-9);
        }
    }

    #[test]
    fn radial_value_is_bin_average() {
        // One mode of amplitude a carries Σ S = N a²/2 (Parseval), all in bin 5: its value is that
        // power shared over every lattice mode the bin holds, not summed.
        let (n, a) = (100usize, 0.8);
        let c = modes(n, n, 1.0, &[(a, 5, 0, 0.0)]);
        let bins = radial_structure_factor(&c, &[n, n], 1.0);
        let dk = 2.0 * PI / n as f64;
        let count = (0..n * n)
            .filter(|&i| {
                let (mx, my) = (fold(i % n, n) as f64, fold(i / n, n) as f64);
                mx.hypot(my).round() == 5.0
            })
            .count();
        let (k, s) = bins
            .iter()
            .copied()
            .find(|&(k, _)| (k - 5.0 * dk).abs() < 1e-12)
            .unwrap();
        assert!((k - 5.0 * dk).abs() < 1e-12);
        let expect = (n * n) as f64 * a * a / 2.0 / count as f64;
        assert!(
            (s - expect).abs() < 1e-9 * expect,
            "{s} vs {expect} ({count} modes)"
        );
        assert!(bins
            .iter()
            .filter(|b| (b.0 - 5.0 * dk).abs() > 1e-9)
            .all(|b| b.1 < 1e-20));
    }

    /// Field of 0.3 + Σ_j a_j cos(2π m_j·x/L + φ_j) on an n0 × n1 × n2 lattice, x at particle
    /// positions.
    fn modes_3d(n: [usize; 3], spacing: f64, list: &[(f64, [i64; 3], f64)]) -> Vec<f64> {
        let mut c = Vec::with_capacity(n[0] * n[1] * n[2]);
        for iz in 0..n[2] {
            for iy in 0..n[1] {
                for ix in 0..n[0] {
                    let x = [ix, iy, iz].map(|i| (i as f64 + 0.5) * spacing);
                    let v: f64 = list
                        .iter()
                        .map(|&(a, m, ph)| {
                            let arg: f64 = (0..3)
                                .map(|d| m[d] as f64 * x[d] / (n[d] as f64 * spacing))
                                .sum();
                            a * (2.0 * PI * arg + ph).cos()
                        })
                        .sum();
                    c.push(0.3 + v);
                }
            }
        }
        c
    }

    #[test]
    fn single_mode_in_3d() {
        // (1, 2, 2) has |m| = 3 on a 24³ cube: k = 2π·3/24, length 8, peak in shell 3.
        let n = [24, 24, 24];
        let c = modes_3d(n, 1.0, &[(0.4, [1, 2, 2], 0.9)]);
        let sf = structure_factor(&c, &n, 1.0);
        println!("{sf:?}");
        assert!((sf.k_mean - 2.0 * PI * 3.0 / 24.0).abs() < 1e-12, "{sf:?}");
        assert!((sf.k_peak - 2.0 * PI * 3.0 / 24.0).abs() < 1e-12, "{sf:?}");
        assert!((sf.length_mean - 8.0).abs() < 1e-9);
        assert!((sf.length_peak - 8.0).abs() < 1e-9);
        // Along each axis of a box with three different sides (catches a stride mix-up): mode 4
        // along z of 16 is k = π/2, which is shell 6 of dk = 2π/24.
        let n = [24, 20, 16];
        for (m, len) in [([4, 0, 0], 24.0), ([0, 4, 0], 20.0), ([0, 0, 4], 16.0)] {
            let sf = structure_factor(&modes_3d(n, 0.5, &[(1.0, m, 0.2)]), &n, 0.5);
            let k = 2.0 * PI * 4.0 / (len * 0.5);
            assert!((sf.k_mean - k).abs() < 1e-12, "{m:?}: {sf:?}");
            assert!(
                (sf.length_mean - len * 0.5 / 4.0).abs() < 1e-9,
                "{m:?}: {sf:?}"
            );
        }
        let sf = structure_factor(&modes_3d(n, 1.0, &[(1.0, [0, 0, 4], 0.2)]), &n, 1.0);
        assert!((sf.k_peak - 6.0 * 2.0 * PI / 24.0).abs() < 1e-12, "{sf:?}");
    }

    #[test]
    fn shell_average_and_parseval_in_3d() {
        // One mode of amplitude a carries Σ S = N a²/2; the shell |m| ≈ 3 shares it over every
        // lattice mode whose |m| rounds to 3 (counted here independently), all other shells 0.
        let (l, a) = (16usize, 0.8);
        let n = [l, l, l];
        let c = modes_3d(n, 1.0, &[(a, [1, 2, 2], 0.0)]);
        let mean = c.iter().sum::<f64>() / c.len() as f64;
        let var: f64 = c.iter().map(|v| (v - mean).powi(2)).sum();
        let total: f64 = power_spectrum(&c, &n, 1.0).iter().map(|m| m.1).sum();
        assert!((total - var).abs() < 1e-10 * var, "{total} vs {var}");
        let signed = |i: usize| fold(i, l) as f64;
        let count = (0..l * l * l)
            .filter(|&i| {
                let (x, y, z) = (signed(i % l), signed(i / l % l), signed(i / (l * l)));
                (x * x + y * y + z * z).sqrt().round() == 3.0
            })
            .count();
        let dk = 2.0 * PI / l as f64;
        let bins = radial_structure_factor(&c, &n, 1.0);
        let (_, s) = bins
            .iter()
            .copied()
            .find(|&(k, _)| (k - 3.0 * dk).abs() < 1e-12)
            .unwrap();
        let expect = (l * l * l) as f64 * a * a / 2.0 / count as f64;
        assert!(
            (s - expect).abs() < 1e-9 * expect,
            "{s} vs {expect} ({count} modes)"
        );
        assert!(bins
            .iter()
            .filter(|b| (b.0 - 3.0 * dk).abs() > 1e-9)
            .all(|b| b.1 < 1e-20));
        // A constant 3D field has no length.
        let sf = structure_factor(&vec![0.4; l * l * l], &n, 1.0);
        assert_eq!(sf.length_mean, f64::INFINITY);
    }

    #[test]
    fn fold_range() {
        assert_eq!(
            (0..4).map(|m| fold(m, 4)).collect::<Vec<_>>(),
            [0, 1, -2, -1]
        );
        assert_eq!(
            (0..5).map(|m| fold(m, 5)).collect::<Vec<_>>(),
            [0, 1, 2, -2, -1]
        );
    }
}
