//! The unit Laplacian of a lattice periodic along every axis but the last, stored as one stencil
//! per layer (a row of particles in 2D, a plane in 3D) instead of as a sparse matrix.
//!
//! Along the periodic axes the operator is translation invariant, so every particle of a layer
//! has the same neighbours shifted; only the layers near a free last axis differ (fewer
//! neighbours, Shepard volumes). A 3D lattice of 128³ particles with support 3.1 has about 120
//! neighbours per particle: its CSR matrix would take 4 GB and the neighbour lists it is built
//! from 7 GB more, while its layer stencils take a few hundred kB. The product runs row by row over
//! contiguous memory, which also makes it faster than the indexed CSR loop.

use super::{norm, pair_weight};
use crate::geometry::Lattice;
use crate::kernel::Kernel;
use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;
use std::sync::Mutex;

/// One neighbour in a layer's stencil: particle (ix, iy) of the layer reaches particle
/// (ix + dx mod nx, iy + dy mod ny) of layer `layer` with `weight` (the diagonal included).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Entry {
    dx: usize,
    dy: usize,
    layer: usize,
    weight: f64,
}

/// The stencil of each layer of a lattice periodic along all axes but the last.
pub(crate) struct LayerStencils {
    /// Particles along the periodic axes: [nx, ny] in 3D, [nx, 1] in 2D.
    plane: [usize; 2],
    layers: Vec<Vec<Entry>>,
    /// The largest |offset| along x of any entry; each entry's column offset in a padded row
    /// (`with_padded`); whether the products take the blocked path (`blocked_row`): x long
    /// enough for one block and for the offsets to be unambiguous.
    reach: usize,
    shifts: Vec<Vec<usize>>,
    blocked: bool,
    /// Padded copies of the vectors a product reads, kept for reuse: a product takes one of its
    /// size and gives it back, so once each concurrent caller has had one no product allocates.
    pads: Mutex<Vec<Vec<f64>>>,
}

/// Columns one register block of `blocked_row` and of `blocked_pair_row` computes.
const BLOCK: usize = 32;
const PAIR_BLOCK: usize = 8;

impl LayerStencils {
    fn new(plane: [usize; 2], layers: Vec<Vec<Entry>>) -> Self {
        let nx = plane[0];
        let reach = layers
            .iter()
            .flatten()
            .map(|e| e.dx.min(nx - e.dx))
            .max()
            .unwrap_or(0);
        // Offset dx along x, or dx − nx where the neighbour lies to the left.
        let shift = |e: &Entry| {
            if e.dx <= reach {
                reach + e.dx
            } else {
                reach + e.dx - nx
            }
        };
        let shifts = layers
            .iter()
            .map(|l| l.iter().map(shift).collect())
            .collect();
        LayerStencils {
            plane,
            layers,
            reach,
            shifts,
            blocked: nx >= BLOCK.max(PAIR_BLOCK) && nx > 2 * reach,
            pads: Mutex::new(Vec::new()),
        }
    }

    /// Read the stencils off the matrix of a lattice with `plane` particles per layer (particles
    /// numbered along x fastest, then y, then the layer), if every particle of a layer has its
    /// layer's stencil shifted; `None` otherwise.
    pub(crate) fn from_matrix(m: &CsrMatrix<f64>, plane: [usize; 2]) -> Option<LayerStencils> {
        let per_layer = plane[0] * plane[1];
        if per_layer == 0 || !m.nrows().is_multiple_of(per_layer) {
            return None;
        }
        let relative = |i: usize, j: usize| -> Entry {
            let [nx, ny] = plane;
            let (ix, iy) = (i % nx, (i / nx) % ny);
            let (jx, jy) = (j % nx, (j / nx) % ny);
            Entry {
                dx: (jx + nx - ix) % nx,
                dy: (jy + ny - iy) % ny,
                layer: j / per_layer,
                weight: 0.0,
            }
        };
        let row_entries = |i: usize| -> Vec<Entry> {
            let r = m.row(i);
            r.col_indices()
                .iter()
                .zip(r.values())
                .map(|(&j, &v)| Entry {
                    weight: v,
                    ..relative(i, j)
                })
                .collect()
        };
        let layers: Vec<Vec<Entry>> = (0..m.nrows() / per_layer)
            .map(|l| row_entries(l * per_layer))
            .collect();
        // Positions differ in round-off, so the weights agree to round-off, not bitwise.
        let tol = 1e-12 * m.values().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let key = |e: &Entry| (e.layer, e.dy, e.dx);
        let invariant = (0..m.nrows()).into_par_iter().all(|i| {
            let mut got = row_entries(i);
            let mut expected = layers[i / per_layer].clone();
            got.sort_by_key(key);
            expected.sort_by_key(key);
            got.len() == expected.len()
                && got
                    .iter()
                    .zip(&expected)
                    .all(|(a, b)| key(a) == key(b) && (a.weight - b.weight).abs() <= tol)
        });
        invariant.then(|| LayerStencils::new(plane, layers))
    }

    /// The stencils of a 2D or 3D lattice built directly from the kernel, without neighbour lists
    /// or a matrix, and the particle volumes (Shepard, Eqs. 9–10, where the last axis has free
    /// surfaces; the lattice volume where every axis is periodic). `None` unless every axis but
    /// the last is periodic and each periodic axis is longer than the stencil's diameter.
    pub(crate) fn on_lattice(
        lattice: &Lattice,
        kernel: &dyn Kernel,
    ) -> Option<(LayerStencils, Vec<f64>)> {
        let dim = lattice.dim();
        if dim < 2 {
            return None;
        }
        let last = dim - 1;
        if (0..last).any(|a| !lattice.is_periodic(a)) {
            return None;
        }
        let spacing = lattice.spacing;
        let support = kernel.support_radius();
        let reach = (support / spacing).ceil() as i64;
        let plane = if dim == 3 {
            [lattice.counts[0], lattice.counts[1]]
        } else {
            [lattice.counts[0], 1]
        };
        let n_layers = lattice.counts[last] as i64;
        let wrap = |n: usize, o: i64| o.rem_euclid(n as i64) as usize;
        // Neighbour offsets along (x, y, layer) and their distances.
        let mut offsets: Vec<([i64; 3], f64)> = Vec::new();
        let span = |a: usize| if a < dim { -reach..=reach } else { 0..=0 };
        for oz in span(2) {
            for oy in span(1) {
                for ox in span(0) {
                    let o = [ox, oy, oz];
                    let r = norm(&o.map(|v| v as f64 * spacing));
                    if r > 0.0 && r < support {
                        let (planar, layer) = if dim == 3 {
                            ([ox, oy], oz)
                        } else {
                            ([ox, 0], oy)
                        };
                        offsets.push(([planar[0], planar[1], layer], r));
                    }
                }
            }
        }
        // A periodic axis must be longer than the stencil so no particle is reached twice.
        let widest = |axis: usize| {
            offsets
                .iter()
                .map(|(o, _)| o[axis].abs())
                .max()
                .unwrap_or(0)
        };
        let lengths = [plane[0], plane[1], lattice.counts[last]];
        let periodic = [true, true, lattice.is_periodic(last)];
        if (0..3).any(|a| periodic[a] && lengths[a] as i64 <= 2 * widest(a)) {
            return None;
        }
        let periodic_last = lattice.is_periodic(last);
        let neighbour_layer = |l: i64, o: i64| -> Option<usize> {
            let j = l + o;
            if periodic_last {
                Some(wrap(n_layers as usize, j))
            } else {
                (0..n_layers).contains(&j).then_some(j as usize)
            }
        };
        let v0 = lattice.particle_volume();
        let layer_volume: Vec<f64> = (0..n_layers)
            .map(|l| {
                if lattice.fully_periodic() {
                    return v0;
                }
                // Uniform masses ρ0 V0 and volumes V0, as the neighbour-list path does.
                let w0 = kernel.w(0.0);
                let (mut num, mut den) = (v0 * w0, v0 * w0);
                for (o, r) in &offsets {
                    if neighbour_layer(l, o[2]).is_some() {
                        let w = kernel.w(*r);
                        num += v0 * w;
                        den += v0 * w;
                    }
                }
                v0 / (num / den)
            })
            .collect();
        let layers = (0..n_layers)
            .map(|l| {
                let mut entries: Vec<Entry> = Vec::with_capacity(offsets.len() + 1);
                let mut diagonal = 0.0;
                for (o, r) in &offsets {
                    if let Some(layer) = neighbour_layer(l, o[2]) {
                        let w = 2.0 * pair_weight(kernel, layer_volume[layer], *r);
                        entries.push(Entry {
                            dx: wrap(plane[0], o[0]),
                            dy: wrap(plane[1], o[1]),
                            layer,
                            weight: -w,
                        });
                        diagonal += w;
                    }
                }
                entries.push(Entry {
                    dx: 0,
                    dy: 0,
                    layer: l as usize,
                    weight: diagonal,
                });
                // Source rows in memory order, for the cache.
                entries.sort_by_key(|e| (e.layer, e.dy, e.dx));
                entries
            })
            .collect();
        let per_layer = plane[0] * plane[1];
        let volume = (0..lattice.len())
            .map(|i| layer_volume[i / per_layer])
            .collect();
        Some((LayerStencils::new(plane, layers), volume))
    }

    pub(crate) fn len(&self) -> usize {
        self.plane[0] * self.plane[1] * self.layers.len()
    }

    /// Particles along the periodic axes: [nx, ny] in 3D, [nx, 1] in 2D.
    pub(crate) fn plane(&self) -> [usize; 2] {
        self.plane
    }

    pub(crate) fn layer_count(&self) -> usize {
        self.layers.len()
    }

    /// The stencil of layer `l`: `(dx, dy, layer, weight)` with offsets taken mod nx and ny.
    pub(crate) fn stencil_of(
        &self,
        l: usize,
    ) -> impl Iterator<Item = (usize, usize, usize, f64)> + '_ {
        self.layers[l]
            .iter()
            .map(|e| (e.dx, e.dy, e.layer, e.weight))
    }

    /// Stored entries of the equivalent matrix (the diagonal included).
    pub(crate) fn nnz(&self) -> usize {
        self.plane[0] * self.plane[1] * self.layers.iter().map(Vec::len).sum::<usize>()
    }

    /// Fewest and most neighbours of a particle (the diagonal not counted).
    pub(crate) fn neighbour_range(&self) -> (usize, usize) {
        let counts = self.layers.iter().map(|l| l.len() - 1);
        (counts.clone().min().unwrap_or(0), counts.max().unwrap_or(0))
    }

    pub(crate) fn apply(&self, x: &[f64], y: &mut [f64]) {
        if !self.blocked {
            y.par_chunks_mut(self.plane[0])
                .enumerate()
                .for_each(|(r, row)| self.apply_row(x, r, row));
            return;
        }
        self.with_padded_copy(x, true, |xp| {
            y.par_chunks_mut(self.plane[0])
                .enumerate()
                .for_each(|(r, row)| self.blocked_row(xp, r, row));
        });
    }

    /// The same rows one after the other: bitwise the parallel result (each row is summed in the
    /// same order), without the scheduler's cost on small lattices.
    pub(crate) fn apply_serial(&self, x: &[f64], y: &mut [f64]) {
        let rows = y.chunks_mut(self.plane[0]).enumerate();
        if !self.blocked {
            rows.for_each(|(r, row)| self.apply_row(x, r, row));
            return;
        }
        self.with_padded_copy(x, false, |xp| {
            rows.for_each(|(r, row)| self.blocked_row(xp, r, row));
        });
    }

    /// `f` of a padded copy of `lanes` fields interleaved (particle-major: the `lanes` values of
    /// a particle side by side): row k (nx particles along x) written by `fill(k, row)`, with
    /// `reach` wrapped particles on each side, so that every neighbour of a row is a contiguous
    /// read.
    fn with_padded(
        &self,
        lanes: usize,
        parallel: bool,
        fill: impl Fn(usize, &mut [f64]) + Sync,
        f: impl FnOnce(&[f64]),
    ) {
        let (nx, reach) = (self.plane[0] * lanes, self.reach * lanes);
        let stride = nx + 2 * reach;
        let rows = self.len() / self.plane[0];
        let take = || self.pads.lock().unwrap_or_else(|e| e.into_inner());
        // One of this size (products of one and of four lanes alternate): every value is
        // written below, and resizing another would first zero it.
        let mut pad = {
            let mut pads = take();
            match pads.iter().position(|p| p.len() == rows * stride) {
                Some(k) => pads.swap_remove(k),
                None => vec![0.0; rows * stride],
            }
        };
        let copy = |(k, dst): (usize, &mut [f64])| {
            fill(k, &mut dst[reach..reach + nx]);
            dst.copy_within(nx..nx + reach, 0);
            dst.copy_within(reach..2 * reach, reach + nx);
        };
        // In parallel only where the copy is long (the NIPS scene's one field is 1 MB, its four
        // 4 MB; a 100 × 100 scene's one 80 kB); each task copies at least 64 rows.
        if parallel && pad.len() >= 1 << 17 {
            pad.par_chunks_exact_mut(stride)
                .enumerate()
                .with_min_len(64)
                .for_each(copy);
        } else {
            pad.chunks_exact_mut(stride).enumerate().for_each(copy);
        }
        f(&pad);
        take().push(pad);
    }

    /// `with_padded` of a copy of `x`.
    fn with_padded_copy(&self, x: &[f64], parallel: bool, f: impl FnOnce(&[f64])) {
        let nx = self.plane[0];
        let fill = |k: usize, row: &mut [f64]| row.copy_from_slice(&x[k * nx..][..nx]);
        self.with_padded(1, parallel, fill, f);
    }

    /// Row `r` of `L x` from the padded `xp`, `BLOCK` columns at a time with the sums in
    /// registers across the stencil's entries (the plain row adds each entry's pass into memory,
    /// which bounds it by loads and stores; a block of 32 is 8 independent AVX sums, enough to
    /// hide the adds' latency). Each column is summed in entry order, as in `apply_row`, so the
    /// two are bitwise equal; the last block is shifted back to end at nx and recomputes a few
    /// columns to the same values.
    fn blocked_row(&self, xp: &[f64], r: usize, row: &mut [f64]) {
        let [nx, ny] = self.plane;
        let (layer, iy) = (r / ny, r % ny);
        let stride = nx + 2 * self.reach;
        let entries = self.layers[layer].iter().zip(&self.shifts[layer]);
        let mut c = 0;
        loop {
            let c0 = c.min(nx - BLOCK);
            let mut acc = [0.0; BLOCK];
            for (e, &shift) in entries.clone() {
                let jy = if iy + e.dy >= ny {
                    iy + e.dy - ny
                } else {
                    iy + e.dy
                };
                let src: &[f64; BLOCK] = xp[(e.layer * ny + jy) * stride + shift + c0..][..BLOCK]
                    .try_into()
                    .unwrap();
                for k in 0..BLOCK {
                    acc[k] += e.weight * src[k];
                }
            }
            row[c0..c0 + BLOCK].copy_from_slice(&acc);
            if c0 + BLOCK == nx {
                break;
            }
            c += BLOCK;
        }
    }

    /// The two-field mobility product `[yp, yn] = [[L_{M_PP}, L_{M_PN}], [L_{M_PN}, L_{M_NN}]]
    /// [xp, xn]`, what `MobilityLaplacian::apply_pair` computes from its stored pair weights,
    /// from the particles' `m` = [M_PP, M_PN, M_NN] and `sm` = [S M_PP, S M_PN, S M_NN] (S this
    /// stencil, `apply`). Rows in parallel when `parallel`; bitwise the same.
    ///
    /// The blocked rows use the product rule of the pair form: since every row of S sums to 0,
    /// Σ_j S_ij ½(M_i + M_j)(x_j − x_i) = ½ (M S x + S(M x) − x S M)_i exactly, so a product is
    /// the stencil applied to x and to M x (four fields) instead of pair means formed at every
    /// entry (five fields and three times the arithmetic). S M changes only with M. The other
    /// rows (`pair_row`) sum the pair form itself; the two agree to round-off.
    pub(crate) fn apply_pair(
        &self,
        m: [&[f64]; 3],
        sm: [&[f64]; 3],
        x: [&[f64]; 2],
        [yp, yn]: [&mut [f64]; 2],
        parallel: bool,
    ) {
        let nx = self.plane[0];
        let mut rows = |row: &(dyn Fn(usize, [&mut [f64]; 2]) + Sync)| {
            if parallel {
                yp.par_chunks_mut(nx)
                    .zip(yn.par_chunks_mut(nx))
                    .enumerate()
                    .for_each(|(r, (a, b))| row(r, [a, b]));
            } else {
                for (r, (a, b)) in yp.chunks_mut(nx).zip(yn.chunks_mut(nx)).enumerate() {
                    row(r, [a, b]);
                }
            }
        };
        if !self.blocked {
            return rows(&|r, y| self.pair_row(m, x, r, y));
        }
        // The padded x_P, x_N, (M x)_P, (M x)_N, interleaved: one entry's reads of a block are
        // one contiguous run.
        let fill = |k: usize, row: &mut [f64]| {
            let at = k * nx;
            let [xp, xn] = x.map(|x| &x[at..][..nx]);
            let [mpp, mpn, mnn] = m.map(|m| &m[at..][..nx]);
            for (c, v) in row.chunks_exact_mut(4).enumerate() {
                let (p, q) = (xp[c], xn[c]);
                v.copy_from_slice(&[p, q, mpp[c] * p + mpn[c] * q, mpn[c] * p + mnn[c] * q]);
            }
        };
        self.with_padded(4, parallel, fill, |pad| {
            rows(&|r, y| self.blocked_pair_row(m, sm, x, pad, r, y))
        });
    }

    /// Row `r` of `apply_pair` by the product rule, from the padded and interleaved x_P, x_N,
    /// (M x)_P, (M x)_N: the four stencil sums of `PAIR_BLOCK` columns at a time in registers, as
    /// `blocked_row`.
    fn blocked_pair_row<'a>(
        &self,
        m: [&'a [f64]; 3],
        sm: [&'a [f64]; 3],
        x: [&'a [f64]; 2],
        pad: &[f64],
        r: usize,
        [yp, yn]: [&mut [f64]; 2],
    ) {
        const B: usize = PAIR_BLOCK;
        const L: usize = 4 * B;
        let [nx, ny] = self.plane;
        let (layer, iy) = (r / ny, r % ny);
        let stride = nx + 2 * self.reach;
        let entries = self.layers[layer].iter().zip(&self.shifts[layer]);
        let own = |f: [&'a [f64]; 3]| f.map(|f| &f[r * nx..][..nx]);
        let ([mpp, mpn, mnn], [spp, spn, snn]) = (own(m), own(sm));
        let [xp, xn] = x.map(|f| &f[r * nx..][..nx]);
        let mut c = 0;
        loop {
            let c0 = c.min(nx - B);
            let mut acc = [0.0; L];
            for (e, &shift) in entries.clone() {
                let jy = if iy + e.dy >= ny {
                    iy + e.dy - ny
                } else {
                    iy + e.dy
                };
                let at = 4 * ((e.layer * ny + jy) * stride + shift + c0);
                let src: &[f64; L] = pad[at..][..L].try_into().unwrap();
                for k in 0..L {
                    acc[k] += e.weight * src[k];
                }
            }
            for k in 0..B {
                let i = c0 + k;
                let (p, q) = (xp[i], xn[i]);
                let [sxp, sxn, sqp, sqn] = acc[4 * k..][..4] else {
                    unreachable!()
                };
                yp[i] = 0.5 * (mpp[i] * sxp + mpn[i] * sxn + sqp - p * spp[i] - q * spn[i]);
                yn[i] = 0.5 * (mpn[i] * sxp + mnn[i] * sxn + sqn - p * spn[i] - q * snn[i]);
            }
            if c0 + B == nx {
                break;
            }
            c += B;
        }
    }

    /// `MobilityLaplacian::diagonals` of the pair means of `m` on these stencils, without the
    /// pair weights: km_i = Σ_j ½(m_i + m_j) S_ij and kmk_i = km_i k_i + Σ_j ½(m_i + m_j) S_ij²
    /// over the neighbours j of i.
    pub(crate) fn mobility_diagonals(&self, m: &[f64], k: &[f64], km: &mut [f64], kmk: &mut [f64]) {
        let [nx, ny] = self.plane;
        km.par_chunks_mut(nx)
            .zip(kmk.par_chunks_mut(nx))
            .enumerate()
            .for_each(|(r, (km, kmk))| {
                let (layer, iy) = (r / ny, r % ny);
                let own = &m[r * nx..][..nx];
                km.iter_mut().for_each(|v| *v = 0.0);
                kmk.iter_mut().for_each(|v| *v = 0.0);
                for e in &self.layers[layer] {
                    if (e.dx, e.dy, e.layer) == (0, 0, layer) {
                        continue;
                    }
                    let src = &m[(e.layer * ny + (iy + e.dy) % ny) * nx..][..nx];
                    let w = e.weight;
                    // Neighbour of column c is column (c + dx) mod nx.
                    for c in 0..nx {
                        let j = if c + e.dx >= nx {
                            c + e.dx - nx
                        } else {
                            c + e.dx
                        };
                        let mw = 0.5 * (own[c] + src[j]) * w;
                        km[c] += mw;
                        kmk[c] += mw * w;
                    }
                }
                for c in 0..nx {
                    kmk[c] += km[c] * k[r * nx + c];
                }
            });
    }

    /// Row `r` of `apply_pair`.
    fn pair_row(&self, m: [&[f64]; 3], x: [&[f64]; 2], r: usize, [yp, yn]: [&mut [f64]; 2]) {
        let [nx, ny] = self.plane;
        let (layer, iy) = (r / ny, r % ny);
        // This row's M_PP, M_PN, M_NN, x_P, x_N, and a neighbour row's from `at` on.
        let fields = [m[0], m[1], m[2], x[0], x[1]];
        let own = fields.map(|f| &f[r * nx..][..nx]);
        yp.iter_mut().for_each(|v| *v = 0.0);
        yn.iter_mut().for_each(|v| *v = 0.0);
        for e in &self.layers[layer] {
            if (e.dx, e.dy, e.layer) == (0, 0, layer) {
                continue;
            }
            let src = (e.layer * ny + (iy + e.dy) % ny) * nx;
            // Neighbour of column ix is column (ix + dx) mod nx: two contiguous pieces.
            let split = nx - e.dx;
            let (yp_head, yp_tail) = yp.split_at_mut(split);
            let (yn_head, yn_tail) = yn.split_at_mut(split);
            let head = fields.map(|f| &f[src + e.dx..][..split]);
            let tail = fields.map(|f| &f[src..][..e.dx]);
            let own_head = own.map(|f| &f[..split]);
            let own_tail = own.map(|f| &f[split..]);
            pair_terms(e.weight, own_head, head, [yp_head, yn_head]);
            pair_terms(e.weight, own_tail, tail, [yp_tail, yn_tail]);
        }
    }

    /// Row `r` (y index iy of layer l, r = l·ny + iy) of `L x`.
    fn apply_row(&self, x: &[f64], r: usize, row: &mut [f64]) {
        let [nx, ny] = self.plane;
        let (layer, iy) = (r / ny, r % ny);
        row.iter_mut().for_each(|v| *v = 0.0);
        for e in &self.layers[layer] {
            let jy = (iy + e.dy) % ny;
            let src = &x[(e.layer * ny + jy) * nx..][..nx];
            let w = e.weight;
            // Neighbour of column ix is column (ix + dx) mod nx: two contiguous pieces.
            let (head, tail) = row.split_at_mut(nx - e.dx);
            for (v, &s) in head.iter_mut().zip(&src[e.dx..]) {
                *v += w * s;
            }
            for (v, &s) in tail.iter_mut().zip(&src[..e.dx]) {
                *v += w * s;
            }
        }
    }

    /// The equivalent sparse matrix, for the solvers and operators that need one (sparse
    /// Cholesky, CG, a variable mobility).
    pub(crate) fn to_csr(&self) -> CsrMatrix<f64> {
        let [nx, ny] = self.plane;
        let per_layer = nx * ny;
        let rows: Vec<Vec<(usize, f64)>> = (0..self.len())
            .into_par_iter()
            .map(|i| {
                let (ix, iy) = (i % nx, (i / nx) % ny);
                let mut row: Vec<(usize, f64)> = self.layers[i / per_layer]
                    .iter()
                    .map(|e| {
                        let j = (ix + e.dx) % nx + nx * ((iy + e.dy) % ny) + per_layer * e.layer;
                        (j, e.weight)
                    })
                    .collect();
                row.sort_by_key(|e| e.0);
                row
            })
            .collect();
        let mut offsets = Vec::with_capacity(self.len() + 1);
        offsets.push(0);
        let nnz = self.nnz();
        let (mut cols, mut vals) = (Vec::with_capacity(nnz), Vec::with_capacity(nnz));
        for row in rows {
            for (j, v) in row {
                cols.push(j);
                vals.push(v);
            }
            offsets.push(cols.len());
        }
        CsrMatrix::try_from_csr_data(self.len(), self.len(), offsets, cols, vals)
            .expect("rows are sorted and in range")
    }
}

/// One stencil entry's terms of `pair_row` on equally long pieces: the particles' own
/// [M_PP, M_PN, M_NN, x_P, x_N] and their neighbours', with the CSR path's arithmetic per term.
fn pair_terms(w: f64, own: [&[f64]; 5], nb: [&[f64]; 5], [yp, yn]: [&mut [f64]; 2]) {
    // Every piece cut to one length up front, so the loop has no bounds checks and vectorises.
    let len = yp.len();
    let [app, apn, ann, xp, xn] = own.map(|f| &f[..len]);
    let [bpp, bpn, bnn, zp, zn] = nb.map(|f| &f[..len]);
    let yn = &mut yn[..len];
    for k in 0..len {
        let (a, b, c) = (
            0.5 * (app[k] + bpp[k]) * w,
            0.5 * (apn[k] + bpn[k]) * w,
            0.5 * (ann[k] + bnn[k]) * w,
        );
        let (dp, dn) = (zp[k] - xp[k], zn[k] - xn[k]);
        yp[k] += a * dp + b * dn;
        yn[k] += b * dp + c * dn;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Boundary;
    use crate::kernel::QuinticSpline;
    use crate::neighbors::search;
    use crate::operators::{assemble_laplacian, shepard_density};

    /// The neighbour-list path: Shepard volumes where a surface exists, then the assembled matrix.
    fn assembled(lat: &Lattice, k: &QuinticSpline) -> (CsrMatrix<f64>, Vec<f64>) {
        let nl = search(lat, &lat.positions(), k.support_radius());
        let v0 = lat.particle_volume();
        let mut vol = vec![v0; lat.len()];
        if !lat.fully_periodic() {
            let rho = shepard_density(&nl, k, &vol.clone(), &vol);
            vol.iter_mut().zip(&rho).for_each(|(v, r)| *v = v0 / r);
        }
        (assemble_laplacian(&nl, k, &vol, None), vol)
    }

    fn pattern(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| ((i * 7919) % 1013) as f64 / 1013.0)
            .collect()
    }

    /// The blocked rows (sums in registers, padded copies) are bitwise the plain rows for the
    /// stencil; the two-field pair product's blocked rows (the product rule) equal its plain rows
    /// (the pair form) to round-off. In 2D and 3D, with a free surface (layers with their own
    /// stencils), nx not a multiple of either block, and rows in parallel (bitwise the serial).
    #[test]
    fn blocked_rows_equal_the_plain_rows() {
        let cases = [
            (
                vec![45, 24],
                vec![Boundary::Periodic, Boundary::FreeSurface],
            ),
            (vec![37, 30], vec![Boundary::Periodic; 2]),
            (
                vec![34, 8, 9],
                vec![
                    Boundary::Periodic,
                    Boundary::Periodic,
                    Boundary::FreeSurface,
                ],
            ),
        ];
        for (counts, b) in cases {
            let dim = counts.len();
            let lat = Lattice::new(counts.clone(), 1.0, b);
            let k = QuinticSpline::with_support(3.1, dim);
            let (layers, _) = LayerStencils::on_lattice(&lat, &k).expect("x, y periodic");
            assert!(layers.blocked, "{counts:?} takes the blocked path");
            let n = lat.len();
            let x = pattern(n);
            let field = |shift: usize, scale: f64| -> Vec<f64> {
                (0..n)
                    .map(|i| 0.1 + scale * x[(i + shift) % n].abs())
                    .collect()
            };
            let (plain, mut blocked, mut parallel) = (
                {
                    let mut y = vec![0.0; n];
                    for (r, row) in y.chunks_mut(counts[0]).enumerate() {
                        layers.apply_row(&x, r, row);
                    }
                    y
                },
                vec![0.0; n],
                vec![0.0; n],
            );
            layers.apply_serial(&x, &mut blocked);
            layers.apply(&x, &mut parallel);
            assert_eq!(plain, blocked, "{counts:?} stencil");
            assert_eq!(plain, parallel, "{counts:?} stencil, rows in parallel");

            let (mpp, mpn, mnn, xn) =
                (field(3, 1.0), field(7, -0.2), field(11, 0.8), field(5, 2.0));
            let (m, xs) = ([&mpp[..], &mpn[..], &mnn[..]], [&x[..], &xn[..]]);
            let (mut pp, mut pn) = (vec![0.0; n], vec![0.0; n]);
            for (r, (a, b)) in pp
                .chunks_mut(counts[0])
                .zip(pn.chunks_mut(counts[0]))
                .enumerate()
            {
                layers.pair_row(m, xs, r, [a, b]);
            }
            let sm = m.map(|m| {
                let mut s = vec![0.0; n];
                layers.apply(m, &mut s);
                s
            });
            let sm = [&sm[0][..], &sm[1][..], &sm[2][..]];
            let scale = pp.iter().chain(&pn).fold(0.0f64, |a, v| a.max(v.abs()));
            let mut serial = None;
            for par in [false, true] {
                let (mut bp, mut bn) = (vec![0.0; n], vec![0.0; n]);
                layers.apply_pair(m, sm, xs, [&mut bp, &mut bn], par);
                let (a, b) = (pp.iter().chain(&pn), bp.iter().chain(&bn));
                let worst = a.zip(b).fold(0.0f64, |w, (a, b)| w.max((a - b).abs()));
                assert!(
                    worst < 1e-14 * scale,
                    "{counts:?} pair product: {worst:e} of {scale:e}"
                );
                match &serial {
                    None => serial = Some((bp, bn)),
                    Some(s) => {
                        assert_eq!(s, &(bp, bn), "{counts:?} pair product, rows in parallel")
                    }
                }
            }
        }
    }

    #[test]
    fn direct_stencils_equal_the_assembled_matrix_in_3d_and_2d() {
        let cases = [
            (
                vec![12, 12, 20],
                [
                    Boundary::Periodic,
                    Boundary::Periodic,
                    Boundary::FreeSurface,
                ],
            ),
            (vec![9, 11, 10], [Boundary::Periodic; 3]),
        ];
        for (counts, b) in cases {
            for (support, spacing) in [(3.1, 1.0), (2.4, 0.8)] {
                let dim = counts.len();
                let lat = Lattice::new(counts.clone(), spacing, b[..dim].to_vec());
                let k = QuinticSpline::with_support(support * spacing, dim);
                let (m, vol) = assembled(&lat, &k);
                let (layers, v) = LayerStencils::on_lattice(&lat, &k).expect("x, y periodic");
                assert_eq!(layers.nnz(), m.nnz(), "{counts:?}");
                let dv = vol
                    .iter()
                    .zip(&v)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(dv < 1e-14 * spacing.powi(3), "volumes differ by {dv}");
                let x = pattern(lat.len());
                let (mut a, mut b, mut c) =
                    (vec![0.0; x.len()], vec![0.0; x.len()], vec![0.0; x.len()]);
                layers.apply(&x, &mut a);
                let csr = layers.to_csr();
                crate::operators::Laplacian::new(m.clone(), None).apply_csr(&x, &mut b);
                crate::operators::Laplacian::new(csr, None).apply_csr(&x, &mut c);
                let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                for i in 0..x.len() {
                    assert!(
                        (a[i] - b[i]).abs() < 1e-12 * scale,
                        "{counts:?} row {i}: {} vs {}",
                        a[i],
                        b[i]
                    );
                    assert!((c[i] - b[i]).abs() < 1e-12 * scale, "to_csr row {i}");
                }
                let mut s = vec![0.0; x.len()];
                layers.apply_serial(&x, &mut s);
                assert_eq!(a, s, "serial and parallel products differ");
                // The diagonals of K and K² from the stencils, as from the matrix.
                let n = x.len();
                let diagonals = |l: &crate::operators::Laplacian| {
                    let (mut k, mut kk) = (vec![0.0; n], vec![0.0; n]);
                    l.unit_diagonals(&mut k, &mut kk);
                    (k, kk)
                };
                let on_layers = crate::operators::Laplacian::from_layers(layers);
                let (ks, kks) = diagonals(&on_layers);
                assert!(
                    !on_layers.holds_matrix(),
                    "the diagonals assembled the matrix"
                );
                let (km, kkm) = diagonals(&crate::operators::Laplacian::new(m.clone(), None));
                for i in 0..n {
                    assert!(
                        ks[i] > 0.0 && (ks[i] - km[i]).abs() < 1e-12 * km[i],
                        "k row {i}"
                    );
                    assert!((kks[i] - kkm[i]).abs() < 1e-12 * kkm[i], "k² row {i}");
                }
            }
        }
        // A 2D strip: the same stencils as read off its matrix.
        let lat = Lattice::new(
            vec![16, 13],
            1.0,
            vec![Boundary::Periodic, Boundary::FreeSurface],
        );
        let k = QuinticSpline::with_support(3.1, 2);
        let (m, _) = assembled(&lat, &k);
        let (direct, _) = LayerStencils::on_lattice(&lat, &k).unwrap();
        let read = LayerStencils::from_matrix(&m, [16, 1]).expect("a strip is layered");
        let x = pattern(lat.len());
        let (mut a, mut b) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        direct.apply(&x, &mut a);
        read.apply(&x, &mut b);
        let err = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-13, "2D direct against matrix: {err}");
    }

    #[test]
    fn refused_where_a_planar_axis_is_bounded_or_too_short() {
        let k = QuinticSpline::with_support(3.1, 3);
        let free_x = Lattice::new(
            vec![12, 12, 12],
            1.0,
            vec![
                Boundary::FreeSurface,
                Boundary::Periodic,
                Boundary::Periodic,
            ],
        );
        assert!(LayerStencils::on_lattice(&free_x, &k).is_none());
        let short = Lattice::new(vec![6, 12, 12], 1.0, vec![Boundary::Periodic; 3]);
        assert!(LayerStencils::on_lattice(&short, &k).is_none());
        let lat = Lattice::new(vec![12, 12, 12], 1.0, vec![Boundary::Periodic; 3]);
        let (m, _) = assembled(&lat, &k);
        // A matrix that is not translation invariant is refused too.
        let mut bent = m.clone();
        bent.values_mut()[5] *= 1.01;
        assert!(LayerStencils::from_matrix(&m, [12, 12]).is_some());
        assert!(LayerStencils::from_matrix(&bent, [12, 12]).is_none());
    }
}
