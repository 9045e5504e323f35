//! Corrected SPH Laplacians for disordered particles.
//!
//! Brookshaw's operator ([`super::assemble_laplacian`]) is consistent only where the particles
//! are symmetric about each other: on a disordered set its pointwise error grows like
//! disorder / h. Two replacements:
//!
//! - [`consistent_laplacian`] renormalises it (Fatehi & Manzari 2011, Schwaiger 2008) so that
//!   it is exact for quadratic fields on any particle set. Its pointwise error converges, but
//!   `M L_c` (M = diag of the masses) is **not** symmetric: mass is conserved only to the
//!   discretisation error.
//! - [`conservative_laplacian`] is the mass-symmetric part of it with zero row sums: `M L_s` is
//!   **symmetric**, mass is conserved exactly and constants are in its kernel. Its pointwise
//!   error does not converge on random disorder; its Rayleigh quotient on a smooth mode does,
//!   and that is what growth rates see.
//!
//! The energy-stability argument of the convex-splitting and linearly-stabilised schemes needs
//! `M L` symmetric negative semi-definite. Where the non-symmetric [`consistent_laplacian`] is
//! used that argument is lost, and the H⁻¹ solve, whose matrix is then not symmetric, must use
//! GMRES instead of CG. On a periodic box the conservative part's off-diagonal entries are
//! non-negative, so `M L_s` is negative semi-definite and CG applies.
//!
//! **Free surfaces.** Exact for quadratics at an edge means the consistent operator carries no
//! boundary condition there: it has eigenvalues of positive real part (growing modes), even on
//! a regular lattice, and `M L_s` is indefinite. At the corners of a disordered 3D box the
//! normalisation is nearly singular (weights 10⁷ times the bulk's in a 10×9×11 box at 20 %).
//! Neither operator is fit for a free-surface scene without a boundary treatment.
//!
//! Measured errors and spectra: `results/particles/operators.md`.

// The small dense tensors read more plainly as index loops than as zipped iterators.
#![allow(clippy::needless_range_loop)]

use super::{csr_from_rows, norm};
use crate::kernel::Kernel;
use crate::neighbors::NeighborList;
use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;

/// Independent entries (a, b), a ≤ b, of a symmetric `dim`×`dim` tensor: the unknowns of the
/// normalisation tensor and the equations it satisfies.
fn symmetric_pairs(dim: usize) -> &'static [(usize, usize)] {
    match dim {
        1 => &[(0, 0)],
        2 => &[(0, 0), (1, 1), (0, 1)],
        3 => &[(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)],
        _ => panic!("corrected Laplacian defined for 1, 2 and 3 dimensions, not {dim}"),
    }
}

/// Solve `m x = rhs` (leading `n`×`n` block) in place by Gaussian elimination with partial
/// pivoting; `None` when a pivot falls below 1e-12 of the largest entry (a singular moment
/// matrix: too few neighbours, or all on a line).
fn solve_small(mut m: [[f64; 6]; 6], mut rhs: [f64; 6], n: usize) -> Option<[f64; 6]> {
    let scale = (0..n)
        .flat_map(|r| (0..n).map(move |c| (r, c)))
        .fold(0.0f64, |s, (r, c)| s.max(m[r][c].abs()));
    if !(scale > 0.0) {
        return None;
    }
    for k in 0..n {
        let p = (k..n)
            .max_by(|&a, &b| m[a][k].abs().total_cmp(&m[b][k].abs()))
            .expect("k < n");
        if !(m[p][k].abs() > 1e-12 * scale) {
            return None;
        }
        m.swap(k, p);
        rhs.swap(k, p);
        for r in k + 1..n {
            let f = m[r][k] / m[k][k];
            for c in k..n {
                m[r][c] -= f * m[k][c];
            }
            rhs[r] -= f * rhs[k];
        }
    }
    for k in (0..n).rev() {
        let mut s = rhs[k];
        for c in k + 1..n {
            s -= m[k][c] * rhs[c];
        }
        rhs[k] = s / m[k][k];
    }
    Some(rhs)
}

/// The pair quantities of neighbour entry `p`: `y = x_j − x_i`, `r = |y|` and
/// `ψ = −V_j W'(r)/r ≥ 0`.
#[inline]
fn pair(nl: &NeighborList, kernel: &dyn Kernel, volume: &[f64], p: usize) -> ([f64; 3], f64, f64) {
    let d = &nl.displacement[p];
    let y = [-d[0], -d[1], -d[2]];
    let r = norm(d);
    let psi = -volume[nl.index[p] as usize] * kernel.dw_dr(r) / r;
    (y, r, psi)
}

/// Which normalisation condition fixes the tensor C_i of the pair factors β_ij = ê_ijᵀ C_i ê_ij.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Normalisation {
    /// `Σ_j ψ_ij β_ij [x_ji x_jiᵀ − T_i·(A_i⁻¹ x_ji)] = I`, with the third moment
    /// `T_i = Σ_j ψ_ij x_ji⊗x_ji⊗x_ji`: the gradient term's share of a quadratic included, so the
    /// operator is exact for quadratics.
    Full,
    /// `Σ_j ψ_ij β_ij x_ji x_jiᵀ = I` alone: exact only where the odd moments vanish (a
    /// lattice), so its error stalls on disorder; it has no growing modes at a free surface.
    /// Used by the tests only, to show why the third-moment term is needed.
    #[cfg_attr(not(test), allow(dead_code))]
    SecondMomentOnly,
}

/// The renormalised Laplacian, exact for quadratic fields on any particle set:
///
/// `(L_c g)_i = Σ_j 2 ψ_ij β_ij [(g_j − g_i) − x_ji·(G_i g)]`, with `ψ_ij = −V_j W'(r_ij)/r_ij`,
/// the corrected gradient `G_i g = A_i⁻¹ Σ_j ψ_ij (g_j − g_i) x_ji` (exact for linear g;
/// `A_i = Σ_j ψ_ij x_ji x_jiᵀ` is `[Σ_j V_j x_ji ⊗ ∇W_ij]`) and `β_ij = ê_ijᵀ C_i ê_ij` with the
/// symmetric C_i solved per particle so that quadratics come out exact (see `Normalisation`;
/// at a free surface too, but see the module doc).
///
/// The gradient is taken at i alone, so its term folds into the weights of i's own neighbours:
/// `(L_c g)_i = Σ_j w_ij (g_j − g_i)`, `w_ij = 2 ψ_ij (β_ij − x_ji·A_i⁻¹ Σ_k ψ_ik β_ik x_ki)`,
/// and the matrix has the neighbour list's pattern (rows sorted, diagonal included, as
/// [`super::assemble_laplacian`]); no neighbours of neighbours. A particle whose moment
/// systems are singular (fewer neighbours than unknowns, or all on a line) keeps Brookshaw's row.
pub(crate) fn consistent_laplacian(
    nl: &NeighborList,
    kernel: &dyn Kernel,
    volume: &[f64],
    dim: usize,
) -> CsrMatrix<f64> {
    assemble(nl, kernel, volume, dim, Normalisation::Full)
}

fn assemble(
    nl: &NeighborList,
    kernel: &dyn Kernel,
    volume: &[f64],
    dim: usize,
    normalisation: Normalisation,
) -> CsrMatrix<f64> {
    let n = nl.len();
    let sym = symmetric_pairs(dim);
    let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let range = nl.neighbors(i);
            // The row's pattern: the neighbours (sorted) with the diagonal in its place.
            let mut cols = Vec::with_capacity(range.len() + 1);
            let mut diag_pos = None;
            for p in range.clone() {
                let j = nl.index[p] as usize;
                if diag_pos.is_none() && j > i {
                    diag_pos = Some(cols.len());
                    cols.push(i);
                }
                cols.push(j);
            }
            let diag = diag_pos.unwrap_or_else(|| {
                cols.push(i);
                cols.len() - 1
            });
            let mut vals = vec![0.0; cols.len()];
            let factors = row_factors(nl, kernel, volume, dim, sym, normalisation, i);
            let mut sum = 0.0;
            for (k, p) in range.enumerate() {
                let (y, r, psi) = pair(nl, kernel, volume, p);
                let w = match &factors {
                    Some(f) => {
                        let uy: f64 = (0..dim).map(|a| f.u[a] * y[a]).sum();
                        2.0 * psi * (tensor_form(&f.c, sym, &y, r) - uy)
                    }
                    None => 2.0 * psi,
                };
                vals[if k < diag { k } else { k + 1 }] = w;
                sum += w;
            }
            vals[diag] = -sum;
            (cols, vals)
        })
        .collect();
    csr_from_rows(n, rows)
}

/// What a row needs besides the pair quantities: the normalisation tensor's independent
/// entries `c` and `u = A_i⁻¹ Σ_j ψ_ij β_ij x_ji`.
struct RowFactors {
    c: [f64; 6],
    u: [f64; 3],
}

/// `ê·C ê` for the symmetric C with independent entries `c` (ordered as `sym`), ê = y/r.
#[inline]
fn tensor_form(c: &[f64; 6], sym: &[(usize, usize)], y: &[f64; 3], r: f64) -> f64 {
    let r2 = r * r;
    sym.iter()
        .zip(c)
        .map(|(&(a, b), c)| {
            let f = if a == b { 1.0 } else { 2.0 };
            f * c * y[a] * y[b] / r2
        })
        .sum()
}

/// The normalisation tensor and gradient correction of particle i, or `None` if a moment system
/// is singular.
fn row_factors(
    nl: &NeighborList,
    kernel: &dyn Kernel,
    volume: &[f64],
    dim: usize,
    sym: &[(usize, usize)],
    normalisation: Normalisation,
    i: usize,
) -> Option<RowFactors> {
    let range = nl.neighbors(i);
    // Second and third moments.
    let mut a2 = [[0.0; 3]; 3];
    let mut t3 = [[[0.0; 3]; 3]; 3];
    for p in range.clone() {
        let (y, _, psi) = pair(nl, kernel, volume, p);
        for a in 0..dim {
            for b in 0..dim {
                let s = psi * y[a] * y[b];
                a2[a][b] += s;
                for c in 0..dim {
                    t3[a][b][c] += s * y[c];
                }
            }
        }
    }
    // A⁻¹, column by column.
    let mut a_inv = [[0.0; 3]; 3];
    let mut m = [[0.0; 6]; 6];
    for a in 0..dim {
        for b in 0..dim {
            m[a][b] = a2[a][b];
        }
    }
    for col in 0..dim {
        let mut e = [0.0; 6];
        e[col] = 1.0;
        let x = solve_small(m, e, dim)?;
        for row in 0..dim {
            a_inv[row][col] = x[row];
        }
    }
    // The normalisation system K c = vec(I).
    let ns = sym.len();
    let mut k = [[0.0; 6]; 6];
    for p in range.clone() {
        let (y, r, psi) = pair(nl, kernel, volume, p);
        let mut z = [0.0; 3];
        if normalisation == Normalisation::Full {
            for a in 0..dim {
                z[a] = (0..dim).map(|b| a_inv[a][b] * y[b]).sum();
            }
        }
        let r2 = r * r;
        for (q, &(a, b)) in sym.iter().enumerate() {
            let mut mq = y[a] * y[b];
            for c in 0..dim {
                mq -= t3[a][b][c] * z[c];
            }
            let mq = psi * mq;
            for (col, &(c, d)) in sym.iter().enumerate() {
                let f = if c == d { 1.0 } else { 2.0 };
                k[q][col] += mq * f * y[c] * y[d] / r2;
            }
        }
    }
    let mut rhs = [0.0; 6];
    for (q, &(a, b)) in sym.iter().enumerate() {
        rhs[q] = if a == b { 1.0 } else { 0.0 };
    }
    let c = solve_small(k, rhs, ns)?;
    // u = A⁻¹ Σ_j ψ β y.
    let mut d = [0.0; 3];
    for p in range {
        let (y, r, psi) = pair(nl, kernel, volume, p);
        let beta = tensor_form(&c, sym, &y, r);
        for a in 0..dim {
            d[a] += psi * beta * y[a];
        }
    }
    let mut u = [0.0; 3];
    for a in 0..dim {
        u[a] = (0..dim).map(|b| a_inv[a][b] * d[b]).sum();
    }
    Some(RowFactors { c, u })
}

/// The conservative, mass-symmetric part of a Laplacian L (normally [`consistent_laplacian`]):
/// `S = ½(M L + (M L)ᵀ)` off the diagonal, M = diag(`mass`), the diagonal set so every row of S
/// sums to zero, then `L_s = M⁻¹ S`. So `M L_s = S` is symmetric, `Σ_i m_i (L_s g)_i = 0` for
/// every g (mass conserved exactly) and `L_s 1 = 0`. Rows sorted, diagonal included.
pub(crate) fn conservative_laplacian(consistent: &CsrMatrix<f64>, mass: &[f64]) -> CsrMatrix<f64> {
    let n = consistent.nrows();
    assert_eq!(consistent.ncols(), n, "a Laplacian is square");
    assert_eq!(mass.len(), n, "one mass per row");
    let mut ml = consistent.clone();
    for (i, mut row) in ml.row_iter_mut().enumerate() {
        row.values_mut().iter_mut().for_each(|v| *v *= mass[i]);
    }
    let mlt = ml.transpose();
    let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (a, b) = (ml.row(i), mlt.row(i));
            let (ac, av, bc, bv) = (a.col_indices(), a.values(), b.col_indices(), b.values());
            let mut cols = Vec::with_capacity(ac.len().max(bc.len()) + 1);
            let mut vals = Vec::with_capacity(ac.len().max(bc.len()) + 1);
            let (mut p, mut q) = (0, 0);
            let mut diag = None;
            let mut sum = 0.0;
            // Sorted merge of the two rows: the entries of ½(ML + (ML)ᵀ).
            while p < ac.len() || q < bc.len() {
                let ca = ac.get(p).copied().unwrap_or(usize::MAX);
                let cb = bc.get(q).copied().unwrap_or(usize::MAX);
                let j = ca.min(cb);
                let mut v = 0.0;
                if ca == j {
                    v += av[p];
                    p += 1;
                }
                if cb == j {
                    v += bv[q];
                    q += 1;
                }
                if diag.is_none() && j >= i {
                    diag = Some(cols.len());
                    cols.push(i);
                    vals.push(0.0);
                    if j == i {
                        continue;
                    }
                }
                let s = 0.5 * v;
                cols.push(j);
                vals.push(s);
                sum += s;
            }
            let k = diag.unwrap_or_else(|| {
                cols.push(i);
                vals.push(0.0);
                cols.len() - 1
            });
            vals[k] = -sum;
            vals.iter_mut().for_each(|v| *v /= mass[i]);
            (cols, vals)
        })
        .collect();
    csr_from_rows(n, rows)
}

/// The operator `kernel.laplacian = "corrected"` puts in both levels of the biharmonic: the
/// conservative part ([`conservative_laplacian`]) of the consistent operator, where each particle
/// whose consistent row has a negative weight (at and near a free surface, where exactness
/// leaves no boundary condition) takes Brookshaw's row instead, which carries the natural no-flux
/// condition. Every off-diagonal entry of `M L` is then ≥ 0, so with zero row sums `M L` is
/// symmetric negative semi-definite: conservative, energy-stable and fit for CG. Returns the
/// operator and the number of particles that took Brookshaw's row.
pub(crate) fn corrected_laplacian(
    nl: &NeighborList,
    kernel: &dyn Kernel,
    volume: &[f64],
    dim: usize,
) -> (CsrMatrix<f64>, usize) {
    let consistent = consistent_laplacian(nl, kernel, volume, dim);
    let brookshaw = super::assemble_laplacian(nl, kernel, volume, None);
    let n = consistent.nrows();
    let mut fallback = 0;
    let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..n)
        .map(|i| {
            let row = consistent.row(i);
            let negative = row
                .col_indices()
                .iter()
                .zip(row.values())
                .any(|(&j, &v)| j != i && v < 0.0);
            let row = if negative {
                fallback += 1;
                brookshaw.row(i)
            } else {
                row
            };
            (row.col_indices().to_vec(), row.values().to_vec())
        })
        .collect();
    (
        conservative_laplacian(&csr_from_rows(n, rows), volume),
        fallback,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Boundary, Lattice};
    use crate::kernel::QuinticSpline;
    use crate::neighbors::search;
    use crate::operators::{assemble_laplacian, csr_rows};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    /// Lattice positions (spacing 1) displaced by a uniform [−a, a] spacings per component,
    /// wrapped into the box along periodic axes.
    fn perturbed(lat: &Lattice, a: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dim = lat.dim();
        let mut pos = lat.positions();
        for x in &mut pos {
            for (ax, v) in x.iter_mut().enumerate().take(dim) {
                *v += a * lat.spacing * rng.gen_range(-1.0..=1.0);
                if lat.is_periodic(ax) {
                    let l = lat.box_length(ax);
                    *v = v.rem_euclid(l);
                    if *v >= l {
                        *v -= l;
                    }
                }
            }
        }
        pos
    }

    /// Particles, their neighbours and the default kernel (support 3.1 spacings); unit volumes.
    struct Cloud {
        lat: Lattice,
        pos: Vec<[f64; 3]>,
        nl: NeighborList,
        kernel: QuinticSpline,
        vol: Vec<f64>,
    }

    impl Cloud {
        fn new(counts: &[usize], boundary: Boundary, a: f64, seed: u64) -> Cloud {
            let lat = Lattice::new(counts.to_vec(), 1.0, vec![boundary; counts.len()]);
            let pos = perturbed(&lat, a, seed);
            let kernel = QuinticSpline::with_support(3.1, lat.dim());
            let nl = search(&lat, &pos, kernel.support_radius());
            let vol = vec![1.0; pos.len()];
            Cloud {
                lat,
                pos,
                nl,
                kernel,
                vol,
            }
        }

        fn dim(&self) -> usize {
            self.lat.dim()
        }

        fn brookshaw(&self) -> CsrMatrix<f64> {
            assemble_laplacian(&self.nl, &self.kernel, &self.vol, None)
        }

        fn consistent(&self) -> CsrMatrix<f64> {
            consistent_laplacian(&self.nl, &self.kernel, &self.vol, self.dim())
        }

        fn second_moment_only(&self) -> CsrMatrix<f64> {
            let n = Normalisation::SecondMomentOnly;
            assemble(&self.nl, &self.kernel, &self.vol, self.dim(), n)
        }

        /// Whether particle i is further than one support from every edge of the box (for a
        /// periodic box: from the seam where the unwrapped coordinates jump).
        fn interior(&self, i: usize) -> bool {
            let s = self.kernel.support_radius();
            (0..self.dim()).all(|a| {
                let x = self.pos[i][a];
                x > s && x < self.lat.box_length(a) - s
            })
        }
    }

    fn apply(m: &CsrMatrix<f64>, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        csr_rows(m, x, &mut y, false, |_, s| s);
        y
    }

    /// The matrix as dense rows, each scaled by `mass` when given.
    fn dense(m: &CsrMatrix<f64>, mass: Option<&[f64]>) -> Vec<Vec<f64>> {
        let mut d = vec![vec![0.0; m.ncols()]; m.nrows()];
        for (i, row) in m.row_iter().enumerate() {
            let f = mass.map_or(1.0, |w| w[i]);
            for (&j, &v) in row.col_indices().iter().zip(row.values()) {
                d[i][j] += f * v;
            }
        }
        d
    }

    /// Smallest and largest real part of the eigenvalues (dense).
    fn real_spectrum(m: &CsrMatrix<f64>) -> (f64, f64) {
        let d = dense(m, None);
        let n = m.nrows();
        let ev = faer::Mat::from_fn(n, n, |i, j| d[i][j])
            .eigenvalues()
            .expect("an eigenproblem");
        ev.iter().fold((f64::MAX, f64::MIN), |(lo, hi), z| {
            (lo.min(z.re), hi.max(z.re))
        })
    }

    /// Largest |entry| of each row over the median of those: how far the worst row's weights
    /// stand above the bulk's.
    fn weight_spread(m: &CsrMatrix<f64>) -> f64 {
        let mut top: Vec<f64> = m
            .row_iter()
            .map(|r| r.values().iter().fold(0.0f64, |s, v| s.max(v.abs())))
            .collect();
        top.sort_by(f64::total_cmp);
        top[top.len() - 1] / top[top.len() / 2]
    }

    /// The monomials (x_a − c_a)(x_b − c_b) about the box centre c, plus a linear part and a
    /// constant, with their Laplacians: 2 for a = b, else 0.
    fn quadratics(c: &Cloud) -> Vec<(Vec<f64>, f64)> {
        let centre: Vec<f64> = (0..c.dim()).map(|a| 0.5 * c.lat.box_length(a)).collect();
        symmetric_pairs(c.dim())
            .iter()
            .map(|&(a, b)| {
                let g = c
                    .pos
                    .iter()
                    .map(|x| {
                        (x[a] - centre[a]) * (x[b] - centre[b]) + 0.3 * x[0] - 0.2 * x[1] + 1.5
                    })
                    .collect();
                (g, if a == b { 2.0 } else { 0.0 })
            })
            .collect()
    }

    /// Per particle, the largest |L g − ∇²g| over the quadratics, and the size of the terms
    /// the row sums for them, max over the quadratics of Σ_j |L_ij| |g_j − g_i| (round-off
    /// scale).
    fn quadratic_errors(c: &Cloud, m: &CsrMatrix<f64>) -> Vec<(f64, f64)> {
        let mut out = vec![(0.0f64, 0.0f64); c.pos.len()];
        for (g, lap) in quadratics(c) {
            let lg = apply(m, &g);
            for (i, row) in m.row_iter().enumerate() {
                let size: f64 = row
                    .col_indices()
                    .iter()
                    .zip(row.values())
                    .map(|(&j, v)| (v * (g[j] - g[i])).abs())
                    .sum();
                out[i].0 = out[i].0.max((lg[i] - lap).abs());
                out[i].1 = out[i].1.max(size);
            }
        }
        out
    }

    /// Largest error at the interior particles (further than a support from every edge).
    fn interior_error(c: &Cloud, errors: &[(f64, f64)]) -> f64 {
        (0..c.pos.len())
            .filter(|&i| c.interior(i))
            .fold(0.0, |s, i| s.max(errors[i].0))
    }

    /// Exact to 1e-9 of ∇²(x²) = 2 for every quadratic (with a linear part) on a 20 %-perturbed
    /// box with free surfaces all round: at the interior particles, and in 2D at every particle
    /// (the renormalisation keeps the edges and corners exact too). In 3D the corner rows are
    /// exact only to round-off of their own, much larger, weights (`free_surface_caveats`).
    /// Brookshaw's operator and the second-moment-only normalisation miss by far more, so the
    /// test sees a wrong correction.
    #[test]
    fn consistent_is_exact_for_quadratics_on_a_perturbed_free_box() {
        for counts in [&[20, 17][..], &[10, 9, 11][..]] {
            let c = Cloud::new(counts, Boundary::FreeSurface, 0.2, 11);
            assert!((0..c.pos.len()).any(|i| c.interior(i)));
            let e = quadratic_errors(&c, &c.consistent());
            let inner = interior_error(&c, &e);
            let all = e.iter().fold(0.0f64, |s, e| s.max(e.0));
            eprintln!("{counts:?}: largest error {inner:.1e} in the interior, {all:.1e} in all");
            assert!(inner < 2e-9, "{counts:?}: interior {inner:.1e}");
            for (i, &(err, size)) in e.iter().enumerate() {
                let tol = if c.dim() == 2 {
                    2e-9
                } else {
                    1e-12 * size.max(2.0)
                };
                assert!(
                    err < tol,
                    "{counts:?}: particle {i}, {err:.1e} of {size:.1e}"
                );
            }
            let brookshaw = interior_error(&c, &quadratic_errors(&c, &c.brookshaw()));
            assert!(brookshaw > 0.1, "{counts:?}: Brookshaw {brookshaw:.1e}");
            let second = interior_error(&c, &quadratic_errors(&c, &c.second_moment_only()));
            assert!(second > 1e-2, "{counts:?}: second moment only {second:.1e}");
        }
    }

    /// Zero on linear fields (the corrected gradient is exact for them), at every particle of
    /// a 30 %-perturbed free box, to round-off of the row's terms.
    #[test]
    fn consistent_annihilates_linear_fields() {
        for counts in [&[14, 15][..], &[9, 8, 10][..]] {
            let c = Cloud::new(counts, Boundary::FreeSurface, 0.3, 5);
            let m = c.consistent();
            let g: Vec<f64> = c
                .pos
                .iter()
                .map(|x| 2.0 - 0.7 * x[0] + 0.4 * x[1] + 0.1 * x[2])
                .collect();
            let lg = apply(&m, &g);
            for (i, row) in m.row_iter().enumerate() {
                let size: f64 = row
                    .col_indices()
                    .iter()
                    .zip(row.values())
                    .map(|(&j, v)| (v * (g[j] - g[i])).abs())
                    .sum();
                assert!(lg[i].abs() < 1e-12 * size, "{counts:?}: {i}: {:.1e}", lg[i]);
            }
        }
    }

    /// The conservative part, on a 20 %-perturbed free box with masses varying by ±20 %:
    /// Σ m_i (L_s g)_i = 0 for random g, M L_s symmetric and L_s 1 = 0, each to 1e-12.
    #[test]
    fn conservative_conserves_and_is_mass_symmetric() {
        for counts in [&[16, 13][..], &[7, 8, 6][..]] {
            let c = Cloud::new(counts, Boundary::FreeSurface, 0.2, 3);
            let n = c.pos.len();
            let mut rng = ChaCha8Rng::seed_from_u64(99);
            let mass: Vec<f64> = (0..n).map(|_| rng.gen_range(0.8..1.2)).collect();
            let ls = conservative_laplacian(&c.consistent(), &mass);
            for _ in 0..3 {
                let g: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let lg = apply(&ls, &g);
                let total: f64 = lg.iter().zip(&mass).map(|(l, m)| l * m).sum();
                let size: f64 = lg.iter().zip(&mass).map(|(l, m)| (l * m).abs()).sum();
                assert!(
                    total.abs() < 1e-12 * size,
                    "{counts:?}: {total:.1e} of {size:.1e}"
                );
            }
            let s = dense(&ls, Some(&mass));
            let top = s.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..n {
                let row: f64 = s[i].iter().sum();
                let abs: f64 = s[i].iter().map(|v| v.abs()).sum();
                assert!(
                    row.abs() < 1e-12 * abs,
                    "{counts:?}: row {i} sums to {row:.1e}"
                );
                for j in 0..i {
                    assert!(
                        (s[i][j] - s[j][i]).abs() <= 1e-12 * top,
                        "{counts:?}: ({i}, {j})"
                    );
                }
            }
        }
    }

    /// On periodic boxes (20 and 30 % disorder) the conservative part's off-diagonal entries
    /// are all non-negative, so M L_s is a weighted graph Laplacian: negative semi-definite. The
    /// consistent operator's eigenvalues have non-positive real parts there.
    #[test]
    fn periodic_spectra_are_non_positive() {
        for a in [0.2, 0.3] {
            let c = Cloud::new(&[16, 16], Boundary::Periodic, a, 3);
            let lc = c.consistent();
            let ls = conservative_laplacian(&lc, &c.vol);
            for (i, row) in ls.row_iter().enumerate() {
                for (&j, &v) in row.col_indices().iter().zip(row.values()) {
                    assert!(j == i || v >= 0.0, "a = {a}: ({i}, {j}) = {v:.2e}");
                }
            }
            for (name, m) in [("consistent", &lc), ("conservative", &ls)] {
                let (lo, hi) = real_spectrum(m);
                assert!(
                    hi < 1e-12 * lo.abs(),
                    "a = {a}, {name}: Re λ in [{lo:.3e}, {hi:.3e}]"
                );
            }
        }
    }

    /// The module doc's caveats at a free surface: the consistent operator, exact there but
    /// with no boundary condition in it, has eigenvalues of positive real part even on the
    /// regular lattice, and so has the symmetric M L_s (indefinite); Brookshaw's operator and
    /// the second-moment-only normalisation have none. At the corners of a perturbed 3D box the
    /// normalisation is nearly singular: weights 10⁵× and more above the bulk's.
    #[test]
    fn free_surface_caveats() {
        let c = Cloud::new(&[16, 13], Boundary::FreeSurface, 0.0, 0);
        let lc = c.consistent();
        let ls = conservative_laplacian(&lc, &c.vol);
        for (name, m) in [("consistent", &lc), ("conservative", &ls)] {
            let (lo, hi) = real_spectrum(m);
            assert!(hi > 0.5 * lo.abs(), "{name}: Re λ in [{lo:.3e}, {hi:.3e}]");
        }
        for (name, m) in [
            ("Brookshaw", c.brookshaw()),
            ("second moment", c.second_moment_only()),
        ] {
            let (lo, hi) = real_spectrum(&m);
            assert!(
                hi < 1e-12 * lo.abs(),
                "{name}: Re λ in [{lo:.3e}, {hi:.3e}]"
            );
        }
        let c = Cloud::new(&[10, 9, 11], Boundary::FreeSurface, 0.2, 11);
        let spread = weight_spread(&c.consistent());
        assert!(spread > 1e5, "3D corner weights {spread:.1e}× the bulk's");
    }

    /// On a regular periodic lattice the renormalisation is a uniform scale of Brookshaw's
    /// operator, within 1 %, and the conservative part is the same matrix.
    #[test]
    fn on_a_lattice_both_are_brookshaw_rescaled() {
        for counts in [&[12, 12][..], &[8, 8, 8][..]] {
            let c = Cloud::new(counts, Boundary::Periodic, 0.0, 0);
            let b = c.brookshaw();
            let lc = c.consistent();
            let ls = conservative_laplacian(&lc, &c.vol);
            assert_eq!(b.col_indices(), lc.col_indices());
            assert_eq!(b.col_indices(), ls.col_indices());
            let scale = lc.values()[0] / b.values()[0];
            assert!((scale - 1.0).abs() < 0.01, "{counts:?}: scale {scale}");
            for m in [&lc, &ls] {
                for (x, y) in m.values().iter().zip(b.values()) {
                    assert!((x - scale * y).abs() < 1e-10 * y.abs().max(1e-3));
                }
            }
        }
    }

    /// A particle with too few neighbours for the moment systems keeps Brookshaw's row.
    #[test]
    fn singular_moments_fall_back_to_brookshaw() {
        let lat = Lattice::new(vec![2, 1], 1.0, vec![Boundary::FreeSurface; 2]);
        let kernel = QuinticSpline::with_support(3.1, 2);
        let nl = search(&lat, &lat.positions(), kernel.support_radius());
        let vol = [1.0, 1.0];
        let lc = consistent_laplacian(&nl, &kernel, &vol, 2);
        let b = assemble_laplacian(&nl, &kernel, &vol, None);
        assert_eq!(lc.values(), b.values());
    }

    /// Relative RMS pointwise error and relative Rayleigh-quotient error (R_h/R − 1, negative
    /// when the operator is too weak) of `m` on the mode g, whose Laplacian is `lambda g`.
    fn sinusoid_errors(m: &CsrMatrix<f64>, g: &[f64], lambda: f64, mass: &[f64]) -> [f64; 2] {
        let lg = apply(m, g);
        let (mut e2, mut x2, mut num, mut den) = (0.0, 0.0, 0.0, 0.0);
        for ((l, g), m) in lg.iter().zip(g).zip(mass) {
            e2 += (l - lambda * g).powi(2);
            x2 += (lambda * g).powi(2);
            num += m * g * l;
            den += m * g * g;
        }
        [(e2 / x2).sqrt(), num / den / lambda - 1.0]
    }

    /// A 12³ periodic box at 20 % disorder, three seeds: the consistent operator is exact for
    /// quadratics at the particles a support away from the seam, and on the box-wavelength
    /// sinusoid its error stays within 10 % of its own lattice error (dispersion, 9.6 % at
    /// this resolution) where Brookshaw's grows by more than half.
    #[test]
    fn three_d_periodic_box() {
        let k = 2.0 * PI / 12.0;
        let mode = |c: &Cloud| -> Vec<f64> {
            c.pos
                .iter()
                .map(|x| (k * x[0]).sin() * (k * x[1]).cos() * (k * x[2]).cos())
                .collect()
        };
        let lattice = Cloud::new(&[12, 12, 12], Boundary::Periodic, 0.0, 0);
        let g = mode(&lattice);
        let e0 = [lattice.brookshaw(), lattice.consistent()]
            .map(|m| sinusoid_errors(&m, &g, -3.0 * k * k, &lattice.vol)[0]);
        for seed in 0..3 {
            let c = Cloud::new(&[12, 12, 12], Boundary::Periodic, 0.2, seed);
            let lc = c.consistent();
            let inner = interior_error(&c, &quadratic_errors(&c, &lc));
            assert!(inner < 2e-9, "seed {seed}: interior {inner:.1e}");
            let g = mode(&c);
            let e = [c.brookshaw(), lc].map(|m| sinusoid_errors(&m, &g, -3.0 * k * k, &c.vol)[0]);
            assert!(
                e[1] < 1.1 * e0[1],
                "seed {seed}: consistent {:.3e} vs {:.3e}",
                e[1],
                e0[1]
            );
            assert!(
                e[0] > 1.5 * e0[0],
                "seed {seed}: Brookshaw {:.3e} vs {:.3e}",
                e[0],
                e0[0]
            );
        }
    }

    const OPERATORS: [&str; 4] = [
        "Brookshaw",
        "consistent",
        "conservative",
        "second moment only",
    ];
    const BROOKSHAW: usize = 0;
    const CONSISTENT: usize = 1;
    const CONSERVATIVE: usize = 2;

    /// One cell of the table, for sin(2πx/L) cos(2πy/L) on an n×n periodic box of side L = n at
    /// disorder a: [operator][pointwise, Rayleigh], and the consistent operator's conservation
    /// defects: max_j |Σ_i m_i L_ij| / (max m · max |L_ij|), and on the mode
    /// |Σ_i m_i (L g)_i| / Σ_i |m_i (L g)_i|.
    fn sinusoid_case(n: usize, a: f64, seed: u64) -> ([[f64; 2]; 4], [f64; 2]) {
        let c = Cloud::new(&[n, n], Boundary::Periodic, a, seed);
        let k = 2.0 * PI / n as f64;
        let g: Vec<f64> = c
            .pos
            .iter()
            .map(|x| (k * x[0]).sin() * (k * x[1]).cos())
            .collect();
        let lambda = -2.0 * k * k;
        let lc = c.consistent();
        let ls = conservative_laplacian(&lc, &c.vol);
        let ops = [c.brookshaw(), lc, ls, c.second_moment_only()];
        let errors = ops
            .each_ref()
            .map(|m| sinusoid_errors(m, &g, lambda, &c.vol));
        let lc = &ops[CONSISTENT];
        let mut column = vec![0.0; n * n];
        for (row, m) in lc.row_iter().zip(&c.vol) {
            for (&j, v) in row.col_indices().iter().zip(row.values()) {
                column[j] += m * v;
            }
        }
        let top = lc.values().iter().fold(0.0f64, |s, v| s.max(v.abs()));
        let m_top = c.vol.iter().fold(0.0f64, |s, v| s.max(*v));
        let columns = column.iter().fold(0.0f64, |s, v| s.max(v.abs())) / (m_top * top);
        let lg = apply(lc, &g);
        let total: f64 = lg.iter().zip(&c.vol).map(|(l, m)| l * m).sum();
        let size: f64 = lg.iter().zip(&c.vol).map(|(l, m)| (l * m).abs()).sum();
        (errors, [columns, total.abs() / size])
    }

    /// Means over seeds: `errors[disorder][resolution][operator][pointwise, Rayleigh]`.
    struct Table {
        disorders: Vec<f64>,
        resolutions: Vec<usize>,
        seeds: u64,
        errors: Vec<Vec<[[f64; 2]; 4]>>,
        defects: Vec<Vec<[f64; 2]>>,
    }

    impl Table {
        fn measure(disorders: &[f64], resolutions: &[usize], seeds: u64) -> Table {
            let (nd, nr) = (disorders.len(), resolutions.len());
            let mut errors = vec![vec![[[0.0; 2]; 4]; nr]; nd];
            let mut defects = vec![vec![[0.0; 2]; nr]; nd];
            for (d, &a) in disorders.iter().enumerate() {
                for (r, &n) in resolutions.iter().enumerate() {
                    for seed in 0..seeds {
                        let (e, def) = sinusoid_case(n, a, seed);
                        for (acc, e) in errors[d][r].iter_mut().zip(e) {
                            acc[0] += e[0] / seeds as f64;
                            acc[1] += e[1] / seeds as f64;
                        }
                        defects[d][r][0] += def[0] / seeds as f64;
                        defects[d][r][1] += def[1] / seeds as f64;
                    }
                }
            }
            Table {
                disorders: disorders.to_vec(),
                resolutions: resolutions.to_vec(),
                seeds,
                errors,
                defects,
            }
        }

        /// Observed orders of |error q| of operator `o` between successive resolutions.
        fn orders(&self, d: usize, o: usize, q: usize) -> Vec<f64> {
            let (e, n) = (&self.errors[d], &self.resolutions);
            (1..n.len())
                .map(|r| {
                    let ratio = (e[r - 1][o][q] / e[r][o][q]).abs();
                    ratio.ln() / (n[r] as f64 / n[r - 1] as f64).ln()
                })
                .collect()
        }

        fn disorder(&self, a: f64) -> usize {
            self.disorders
                .iter()
                .position(|&d| d == a)
                .expect("measured")
        }

        fn markdown(&self) -> String {
            let n = &self.resolutions;
            let heads: Vec<String> = n.iter().map(|n| format!("{n}²")).collect();
            let orders: Vec<String> = (1..n.len())
                .map(|r| format!("p {}→{}", n[r - 1], n[r]))
                .collect();
            let rule = |k: usize| "---:|".repeat(k);
            let mut s = String::new();
            for (q, what) in [
                "Relative RMS pointwise error",
                "Rayleigh-quotient error R_h/R − 1",
            ]
            .iter()
            .enumerate()
            {
                s += &format!("\n## {what} (mean of {} seeds)\n\n", self.seeds);
                s += &format!(
                    "| disorder | operator | {} | {} |\n|---|---|{}\n",
                    heads.join(" | "),
                    orders.join(" | "),
                    rule(heads.len() + orders.len())
                );
                for (d, a) in self.disorders.iter().enumerate() {
                    for (o, name) in OPERATORS.iter().enumerate() {
                        let cells: Vec<String> = (0..n.len())
                            .map(|r| format!("{:.2e}", self.errors[d][r][o][q]))
                            .collect();
                        let p: Vec<String> = self
                            .orders(d, o, q)
                            .iter()
                            .map(|p| format!("{p:.2}"))
                            .collect();
                        s += &format!(
                            "| {:.0} % | {name} | {} | {} |\n",
                            100.0 * a,
                            cells.join(" | "),
                            p.join(" | ")
                        );
                    }
                }
            }
            s += "\n## Conservation defect of the consistent operator\n\n";
            s += "Columns: max_j |Σ_i m_i L_ij| / (max m · max |L_ij|). \
                  Mode: |Σ_i m_i (L g)_i| / Σ_i |m_i (L g)_i| on the sinusoid.\n\n";
            s += &format!(
                "| disorder | measure | {} |\n|---|---|{}\n",
                heads.join(" | "),
                rule(heads.len())
            );
            for (d, a) in self.disorders.iter().enumerate() {
                for (q, what) in ["columns", "mode"].iter().enumerate() {
                    let cells: Vec<String> = self.defects[d]
                        .iter()
                        .map(|v| format!("{:.1e}", v[q]))
                        .collect();
                    s += &format!("| {:.0} % | {what} | {} |\n", 100.0 * a, cells.join(" | "));
                }
            }
            s
        }
    }

    /// The error table at 0–30 % disorder, three seeds, 16², 32², 64². At 20 %: Brookshaw's
    /// pointwise error grows with resolution; the consistent operator's falls with observed
    /// order ≥ 1 (measured 1.6 and 1.3) and is 50× smaller than Brookshaw's at 64² (measured
    /// 190×); the conservative operator's Rayleigh error falls with order ≥ 1.2 (measured 2.2
    /// and 1.6).
    #[test]
    fn error_table_converges_for_the_corrected_operators() {
        let t = Table::measure(&[0.0, 0.1, 0.2, 0.3], &[16, 32, 64], 3);
        eprintln!("{}", t.markdown());
        let d = t.disorder(0.2);
        let e = &t.errors[d];
        let b: Vec<f64> = e.iter().map(|r| r[BROOKSHAW][0]).collect();
        assert!(b[0] < b[1] && b[1] < b[2], "Brookshaw {b:?}");
        for p in t.orders(d, CONSISTENT, 0) {
            assert!(p > 1.0, "consistent order {p:.2}");
        }
        assert!(50.0 * e[2][CONSISTENT][0] < e[2][BROOKSHAW][0]);
        for p in t.orders(d, CONSERVATIVE, 1) {
            assert!(p > 1.2, "conservative Rayleigh order {p:.2}");
        }
    }

    /// The spectra of the operators on one periodic and two free-surface boxes, for the record.
    fn spectra_markdown() -> String {
        let mut s = String::from(
            "\n## Spectra (dense eigenvalues, real parts)\n\n\
             | box | disorder | operator | min Re λ | max Re λ |\n|---|---|---|---:|---:|\n",
        );
        for (counts, boundary, a) in [
            ([16, 16], Boundary::Periodic, 0.2),
            ([16, 13], Boundary::FreeSurface, 0.0),
            ([16, 13], Boundary::FreeSurface, 0.2),
        ] {
            let c = Cloud::new(&counts, boundary, a, 3);
            let lc = c.consistent();
            let ls = conservative_laplacian(&lc, &c.vol);
            let ops = [c.brookshaw(), lc, ls, c.second_moment_only()];
            for (m, name) in ops.iter().zip(OPERATORS) {
                let (lo, hi) = real_spectrum(m);
                s += &format!(
                    "| {}×{} {boundary:?} | {:.0} % | {name} | {lo:.2e} | {hi:.2e} |\n",
                    counts[0],
                    counts[1],
                    100.0 * a
                );
            }
        }
        s
    }

    /// Writes `results/particles/operators.md`:
    /// `cargo test --release --lib corrected -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn write_error_table() {
        let t = Table::measure(&[0.0, 0.1, 0.2, 0.3], &[16, 32, 64, 128], 5);
        let body = format!("{}{}", t.markdown(), spectra_markdown());
        println!("{body}");
        let head = "# Corrected SPH Laplacians on disordered particles\n\n\
            Made by `cargo test --release --lib corrected -- --ignored --nocapture` \
            (`write_error_table` in `src/operators/corrected.rs`) on 2026-12-24, on a 2-core \
            AMD EPYC with 24 GiB.\n\n\
            Periodic n×n box of side L = n spacings; particles displaced from the lattice by a \
            uniform [−a, a] spacings per component (the disorder a); g = sin(2πx/L) cos(2πy/L); \
            quintic spline of support 3.1 spacings; volumes = masses = spacing². Operators: \
            Brookshaw's (`assemble_laplacian`), `consistent_laplacian`, its mass-symmetric part \
            `conservative_laplacian`, and the consistent construction normalised by the second \
            moment alone (not exact for quadratics; test-only). p is the observed order between \
            two resolutions.\n";
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/results/particles/operators.md"
        );
        std::fs::create_dir_all(std::path::Path::new(path).parent().expect("a directory"))
            .expect("the results directory");
        std::fs::write(path, format!("{head}{body}")).expect("the table");
    }
}
