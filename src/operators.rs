//! The SPH operators of the paper: Shepard-renormalised density (Eqs. 9–10) and the Brookshaw
//! Laplacian (Eq. 11), assembled once as a sparse matrix; the biharmonic (Eq. 13) is that matrix
//! applied twice (or squared, for the implicit scheme).

use crate::kernel::Kernel;
use crate::neighbors::NeighborList;
use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;
use std::sync::OnceLock;

mod corrected;
mod layers;
pub(crate) use corrected::corrected_laplacian;
pub(crate) use layers::LayerStencils;

/// Summation density (Eq. 8), `ρ_i = Σ_j m_j W_ij` with the self term; falls off near a free surface.
pub fn summation_density(nl: &NeighborList, kernel: &dyn Kernel, mass: &[f64]) -> Vec<f64> {
    (0..nl.len())
        .map(|i| {
            let mut rho = mass[i] * kernel.w(0.0);
            for p in nl.neighbors(i) {
                rho += mass[nl.index[p] as usize] * kernel.w(norm(&nl.displacement[p]));
            }
            rho
        })
        .collect()
}

/// Shepard-renormalised density (Eqs. 9–10): `ρ_i = Σ_j m_j W_ij / Σ_j V_j W_ij`, self term included,
/// with `V_j` the particles' current volumes. Exact (ρ = m/V) for uniform particles, even at an edge.
pub(crate) fn shepard_density(
    nl: &NeighborList,
    kernel: &dyn Kernel,
    mass: &[f64],
    volume: &[f64],
) -> Vec<f64> {
    (0..nl.len())
        .map(|i| {
            let w0 = kernel.w(0.0);
            let (mut num, mut den) = (mass[i] * w0, volume[i] * w0);
            for p in nl.neighbors(i) {
                let j = nl.index[p] as usize;
                let w = kernel.w(norm(&nl.displacement[p]));
                num += mass[j] * w;
                den += volume[j] * w;
            }
            num / den
        })
        .collect()
}

#[inline]
pub(crate) fn norm(d: &[f64; 3]) -> f64 {
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Brookshaw pair weight without the property factor: `V_j W'(r)/r` (negative).
#[inline]
fn pair_weight(kernel: &dyn Kernel, volume_j: f64, r: f64) -> f64 {
    volume_j * kernel.dw_dr(r) / r
}

/// Assemble Eq. 11, `(∇·α∇A)_i = Σ_j V_j (α_i+α_j) W'_ij/r_ij (A_i − A_j)`, as a CSR matrix.
/// `alpha = None` means the unit property (α_i + α_j = 2).
pub(crate) fn assemble_laplacian(
    nl: &NeighborList,
    kernel: &dyn Kernel,
    volume: &[f64],
    alpha: Option<&[f64]>,
) -> CsrMatrix<f64> {
    let n = nl.len();
    let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let range = nl.neighbors(i);
            let mut cols = Vec::with_capacity(range.len() + 1);
            let mut vals = Vec::with_capacity(range.len() + 1);
            let mut diag = 0.0;
            let mut diag_pos = None;
            for p in range {
                let j = nl.index[p] as usize;
                if diag_pos.is_none() && j > i {
                    diag_pos = Some(cols.len());
                    cols.push(i);
                    vals.push(0.0);
                }
                let a = alpha.map_or(2.0, |a| a[i] + a[j]);
                let w = a * pair_weight(kernel, volume[j], norm(&nl.displacement[p]));
                cols.push(j);
                vals.push(-w);
                diag += w;
            }
            let k = diag_pos.unwrap_or_else(|| {
                cols.push(i);
                vals.push(0.0);
                cols.len() - 1
            });
            vals[k] = diag;
            (cols, vals)
        })
        .collect();
    csr_from_rows(n, rows)
}

/// An n × n CSR matrix from rows `(columns, values)` whose columns are sorted.
fn csr_from_rows(n: usize, rows: Vec<(Vec<usize>, Vec<f64>)>) -> CsrMatrix<f64> {
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0);
    let nnz: usize = rows.iter().map(|r| r.0.len()).sum();
    let mut cols = Vec::with_capacity(nnz);
    let mut vals = Vec::with_capacity(nnz);
    for (c, v) in rows {
        cols.extend(c);
        vals.extend(v);
        offsets.push(cols.len());
    }
    CsrMatrix::try_from_csr_data(n, n, offsets, cols, vals).expect("rows are sorted and in range")
}

/// The interior stencil of the unit-property Laplacian on an infinite lattice: displacement
/// `x_i − x_j` and weight `w_j = 2 V W'(r)/r` of every neighbour. Its symbol is
/// `λ(k) = Σ_j w_j (1 − cos k·x_j)`, the exact eigenvalue of the periodic operator for mode k.
#[derive(Clone, Debug)]
pub struct Stencil {
    pub offsets: Vec<[i64; 3]>,
    pub displacement: Vec<[f64; 3]>,
    pub weight: Vec<f64>,
}

impl Stencil {
    pub fn lattice(kernel: &dyn Kernel, spacing: f64, dim: usize) -> Stencil {
        let reach = (kernel.support_radius() / spacing).ceil() as i64;
        let volume = spacing.powi(dim as i32);
        let span = |a: usize| if a < dim { -reach..=reach } else { 0..=0 };
        let mut s = Stencil {
            offsets: vec![],
            displacement: vec![],
            weight: vec![],
        };
        for z in span(2) {
            for y in span(1) {
                for x in span(0) {
                    let d = [x as f64 * spacing, y as f64 * spacing, z as f64 * spacing];
                    let r = norm(&d);
                    if r == 0.0 || r >= kernel.support_radius() {
                        continue;
                    }
                    s.offsets.push([x, y, z]);
                    s.displacement.push(d);
                    s.weight.push(2.0 * pair_weight(kernel, volume, r));
                }
            }
        }
        s
    }

    /// `λ(k) = Σ_j w_j (1 − cos k·x_j)` (non-positive).
    pub fn symbol(&self, k: [f64; 3]) -> f64 {
        self.displacement
            .iter()
            .zip(&self.weight)
            .map(|(d, w)| w * (1.0 - (k[0] * d[0] + k[1] * d[1] + k[2] * d[2]).cos()))
            .sum()
    }

    pub fn len(&self) -> usize {
        self.weight.len()
    }

    pub fn is_empty(&self) -> bool {
        self.weight.is_empty()
    }
}

/// The unit-property Laplacian with a fast product. On a lattice periodic along every axis but the
/// last the operator is translation invariant along those axes, so every layer of particles
/// (fixed last index) shares one stencil and the product runs over it row by row (contiguous,
/// vectorisable) instead of through the CSR indices. 2D lattices keep their assembled matrix and
/// read the stencils off it; 3D lattices build the stencils directly and assemble the matrix
/// only if a solver or a variable mobility asks for it ([`Laplacian::matrix`]).
pub struct Laplacian {
    rows: usize,
    csr: OnceLock<CsrMatrix<f64>>,
    layers: Option<LayerStencils>,
}

impl Laplacian {
    /// `periodic_x_counts`: the lattice's [nx, ny] when it is 2D and periodic along x, enabling
    /// the fast path (kept only if the matrix is verified translation invariant along x).
    pub fn new(matrix: CsrMatrix<f64>, periodic_x_counts: Option<[usize; 2]>) -> Self {
        let layers = periodic_x_counts
            .filter(|[nx, ny]| nx * ny == matrix.nrows())
            .and_then(|[nx, _]| LayerStencils::from_matrix(&matrix, [nx, 1]));
        Laplacian {
            rows: matrix.nrows(),
            csr: OnceLock::from(matrix),
            layers,
        }
    }

    /// The operator of a lattice from its layer stencils alone.
    pub(crate) fn from_layers(layers: LayerStencils) -> Self {
        Laplacian {
            rows: layers.len(),
            csr: OnceLock::new(),
            layers: Some(layers),
        }
    }

    pub fn len(&self) -> usize {
        self.rows
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The layer stencils, where the operator has them.
    pub(crate) fn layers(&self) -> Option<&LayerStencils> {
        self.layers.as_ref()
    }

    /// Whether the row-stencil fast path is in use.
    pub fn has_fast_path(&self) -> bool {
        self.layers.is_some()
    }

    /// The operator as a sparse matrix; on a 3D lattice assembled from the stencils on the first
    /// call (it takes about 16 bytes per neighbour pair: 4 GB at 128³).
    pub fn matrix(&self) -> &CsrMatrix<f64> {
        self.csr.get_or_init(|| {
            self.layers
                .as_ref()
                .expect("a Laplacian holds a matrix or layer stencils")
                .to_csr()
        })
    }

    /// Whether the sparse matrix has been assembled (always on the neighbour-list path; on
    /// layer stencils only once something asked for it).
    pub fn holds_matrix(&self) -> bool {
        self.csr.get().is_some()
    }

    /// Stored entries (the diagonal included), without assembling a matrix.
    pub fn nnz(&self) -> usize {
        match (&self.layers, self.csr.get()) {
            (_, Some(m)) => m.nnz(),
            (Some(l), None) => l.nnz(),
            (None, None) => 0,
        }
    }

    /// Fewest and most neighbours of a particle, without assembling a matrix.
    pub fn neighbour_range(&self) -> (usize, usize) {
        if let Some(l) = &self.layers {
            return l.neighbour_range();
        }
        let offsets = self.matrix().row_offsets();
        let counts = offsets.windows(2).map(|w| w[1] - w[0] - 1);
        (counts.clone().min().unwrap_or(0), counts.max().unwrap_or(0))
    }

    /// The diagonals of K = −L and of K² (this symmetric in its off-diagonal entries, so exact
    /// on a uniform lattice and close with Shepard volumes): k_i = Σ_{j≠i} L_ij and
    /// k_i² + Σ_{j≠i} L_ij², from the layer stencils where the operator has them (no matrix is
    /// assembled).
    pub fn unit_diagonals(&self, k: &mut [f64], kk: &mut [f64]) {
        let row_sums = |entries: &mut dyn Iterator<Item = f64>| {
            entries.fold((0.0, 0.0), |(k1, k2), w| (k1 + w, k2 + w * w))
        };
        let mut fill = |i: usize, (k1, k2): (f64, f64)| {
            k[i] = k1;
            kk[i] = k1 * k1 + k2;
        };
        if let Some(l) = &self.layers {
            let per_layer = l.plane()[0] * l.plane()[1];
            for layer in 0..l.layer_count() {
                let mut off = l
                    .stencil_of(layer)
                    .filter(|&(dx, dy, to, _)| (dx, dy, to) != (0, 0, layer))
                    .map(|e| e.3);
                let sums = row_sums(&mut off);
                (layer * per_layer..(layer + 1) * per_layer).for_each(|i| fill(i, sums));
            }
            return;
        }
        let m = self.matrix();
        let (offsets, cols, vals) = (m.row_offsets(), m.col_indices(), m.values());
        for i in 0..self.rows {
            let mut off = (offsets[i]..offsets[i + 1])
                .filter(|&p| cols[p] != i)
                .map(|p| vals[p]);
            fill(i, row_sums(&mut off));
        }
    }

    /// `y = L x`, by the fastest path available.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        match &self.layers {
            Some(s) => s.apply(x, y),
            None => self.apply_csr(x, y),
        }
    }

    /// `y = L x` by the fastest serial path: for the vector loops of the Newton–Krylov solver,
    /// where on 10⁴ particles the parallel scheduler costs more than it gains. Bitwise `apply`.
    pub(crate) fn apply_serial(&self, x: &[f64], y: &mut [f64]) {
        match &self.layers {
            Some(s) => s.apply_serial(x, y),
            None => self.apply_csr_serial(x, y),
        }
    }

    /// `apply` when `parallel`, else `apply_serial`: bitwise the same either way.
    pub(crate) fn apply_rows(&self, x: &[f64], y: &mut [f64], parallel: bool) {
        if parallel {
            self.apply(x, y)
        } else {
            self.apply_serial(x, y)
        }
    }

    /// `y = L x` through the CSR matrix, rows in parallel.
    pub fn apply_csr(&self, x: &[f64], y: &mut [f64]) {
        csr_rows(self.matrix(), x, y, true, |_, s| s);
    }

    /// The plain serial CSR loop: the baseline the benchmarks compare against.
    pub fn apply_csr_serial(&self, x: &[f64], y: &mut [f64]) {
        csr_rows(self.matrix(), x, y, false, |_, s| s);
    }
}

/// `out[i] = finish(i, Σ_j m_ij x_j)`: the CSR product, of the Laplacian and of the sparse
/// solvers. Each row is summed from 0 in storage order, so the result is the same with the
/// rows in parallel blocks (`parallel`) and without.
#[inline]
pub(crate) fn csr_rows<F>(m: &CsrMatrix<f64>, x: &[f64], out: &mut [f64], parallel: bool, finish: F)
where
    F: Fn(usize, f64) -> f64 + Sync,
{
    let (offsets, cols, vals) = (m.row_offsets(), m.col_indices(), m.values());
    const ROWS: usize = 512;
    let rows = |start: usize, out: &mut [f64]| {
        for (k, o) in out.iter_mut().enumerate() {
            let i = start + k;
            let mut s = 0.0;
            for p in offsets[i]..offsets[i + 1] {
                s += vals[p] * x[cols[p]];
            }
            *o = finish(i, s);
        }
    };
    if parallel {
        out.par_chunks_mut(ROWS)
            .enumerate()
            .for_each(|(b, o)| rows(b * ROWS, o));
    } else {
        rows(0, out);
    }
}

/// The variable-mobility operator of the seed's Eq. 17, `(L_M μ)_i ≈ ∇·(M∇μ)` at particle i:
///
/// `(L_M μ)_i = Σ_j V_j (M_i + M_j) W'(r_ij)/r_ij (μ_i − μ_j) = Σ_j ½(M_i + M_j) w_ij (μ_i − μ_j)`,
///
/// i.e. the unit Laplacian's pair weight `w_ij = 2 V_j W'/r` scaled by the arithmetic pair mean
/// `M̄_ij = ½(M_i + M_j)` (Eq. 17's `(M_i + M_j)` with the factor 2 that Eq. 11 puts in `w_ij`).
/// For a constant M it is `M L`. `V_i w_ij = 2 V_i V_j W'/r` and `M̄_ij` are symmetric in i, j and
/// the sum is over differences, so `Σ_i V_i (L_M μ)_i = 0` for every μ: mass is conserved exactly.
/// The weights live on the unit Laplacian's sparsity pattern and are refreshed in place from a
/// new M, without touching the neighbour lists.
pub struct MobilityLaplacian<'a> {
    base: &'a CsrMatrix<f64>,
    /// The unit Laplacian's layer stencils, where it has them: the pair product's fast path.
    stencils: Option<&'a LayerStencils>,
    /// The row of each stored entry, so the refresh runs over entries in parallel.
    row: Vec<u32>,
    /// M at each particle, as last refreshed.
    mobility: Vec<f64>,
    /// `M̄_ij (−w_ij)` at each off-diagonal entry, 0 on the diagonal.
    values: Vec<f64>,
    /// The stencil applied to M, where `apply_pair` reads it (`for_pair_product` on layer
    /// stencils); empty otherwise.
    stencil_mobility: Vec<f64>,
}

impl<'a> MobilityLaplacian<'a> {
    /// Scratch for the pattern of `base` (the unit Laplacian); weights are zero until `refresh`.
    pub fn new(base: &'a Laplacian) -> Self {
        let m = base.matrix();
        let offsets = m.row_offsets();
        let mut row = Vec::with_capacity(m.nnz());
        for i in 0..m.nrows() {
            row.extend(std::iter::repeat_n(i as u32, offsets[i + 1] - offsets[i]));
        }
        MobilityLaplacian {
            base: m,
            stencils: base.layers(),
            row,
            mobility: vec![0.0; m.nrows()],
            values: vec![0.0; m.nnz()],
            stencil_mobility: Vec::new(),
        }
    }

    /// An entry of the two-field product (`apply_pair`). On layer stencils the product and
    /// `diagonals` read the stencils, M and the stencil applied to M (which `refresh` makes),
    /// so no pair weights are stored or refreshed: only those two and `mobility` serve there.
    pub fn for_pair_product(base: &'a Laplacian) -> Self {
        let Some(stencils) = base.layers() else {
            return Self::new(base);
        };
        let n = base.matrix().nrows();
        MobilityLaplacian {
            base: base.matrix(),
            stencils: Some(stencils),
            row: Vec::new(),
            mobility: vec![0.0; n],
            values: Vec::new(),
            stencil_mobility: vec![0.0; n],
        }
    }

    /// Set M_i = `mobility(c_i)` and the pair weights from it, in place.
    pub fn refresh(&mut self, c: &[f64], mobility: impl Fn(f64) -> f64 + Sync) {
        self.mobility
            .par_iter_mut()
            .zip(c.par_iter())
            .for_each(|(m, &c)| *m = mobility(c));
        let m = &self.mobility;
        self.values
            .par_iter_mut()
            .zip(self.base.values().par_iter())
            .zip(self.base.col_indices().par_iter())
            .zip(self.row.par_iter())
            .for_each(|(((v, &a), &j), &i)| {
                let i = i as usize;
                *v = if i == j { 0.0 } else { 0.5 * (m[i] + m[j]) * a };
            });
        if let Some(st) = self.stencils.filter(|_| !self.stencil_mobility.is_empty()) {
            st.apply(&self.mobility, &mut self.stencil_mobility);
        }
    }

    /// M at each particle, as last refreshed.
    pub fn mobility(&self) -> &[f64] {
        &self.mobility
    }

    /// The diagonals of `K_M = −L_M` and of `K_M K` (K = −L, the unit operator, whose diagonal
    /// `k` is [`Laplacian::unit_diagonals`]; V taken symmetric in the second, so exact on a
    /// uniform lattice and close with Shepard volumes): what a preconditioner needs to compare a
    /// row of the variable-coefficient Newton matrix with its constant-coefficient version.
    pub fn diagonals(&self, k: &[f64], km: &mut [f64], kmk: &mut [f64]) {
        if let Some(st) = self.stencils.filter(|_| self.values.is_empty()) {
            return st.mobility_diagonals(&self.mobility, k, km, kmk);
        }
        let (offsets, cols, base) = (
            self.base.row_offsets(),
            self.base.col_indices(),
            self.base.values(),
        );
        km.par_iter_mut()
            .zip(kmk.par_iter_mut())
            .enumerate()
            .for_each(|(i, (km, kmk))| {
                let (mut s1, mut s2) = (0.0, 0.0);
                for p in offsets[i]..offsets[i + 1] {
                    if cols[p] != i {
                        let (m, a) = (self.values[p], base[p]);
                        s1 += m;
                        s2 += m * a;
                    }
                }
                *km = s1;
                *kmk = s1 * k[i] + s2;
            });
    }

    /// `y_i = Σ_j |(L_M)_ij| (u_i + u_j)` for u ≥ 0: a bound on the round-off that errors u
    /// in the entries of x carry into `L_M x`.
    pub fn apply_abs(&self, u: &[f64], y: &mut [f64]) {
        let (offsets, cols, vals) = (
            self.base.row_offsets(),
            self.base.col_indices(),
            &self.values[..],
        );
        for (i, yi) in y.iter_mut().enumerate() {
            let ui = u[i];
            let mut s = 0.0;
            for p in offsets[i]..offsets[i + 1] {
                s += vals[p].abs() * (u[cols[p]] + ui);
            }
            *yi = s;
        }
    }

    /// `y = L_M x` row after row: bitwise `apply`, for the vector loops of the Newton–Krylov
    /// solver, where on 10⁴ particles the parallel scheduler costs more than it gains.
    pub fn apply_serial(&self, x: &[f64], y: &mut [f64]) {
        let (offsets, cols, vals) = (
            self.base.row_offsets(),
            self.base.col_indices(),
            &self.values[..],
        );
        for (i, yi) in y.iter_mut().enumerate() {
            let xi = x[i];
            let mut s = 0.0;
            for p in offsets[i]..offsets[i + 1] {
                s += vals[p] * (x[cols[p]] - xi);
            }
            *yi = s;
        }
    }

    /// The fluxes' operator of two fields with a 2×2 mobility, `[yp, yn] = [[pp, pn], [pn, nn]]
    /// [xp, xn]` (each entry an operator of one entry of M on the same unit Laplacian), in one
    /// pass over the pattern: the column indices are read once instead of four times, which
    /// the four separate products spend most of their time on. On layer stencils it is the
    /// stencil applied to four fields instead, by the product rule (`LayerStencils::apply_pair`;
    /// the same operator to round-off), for entries made by `for_pair_product`. Rows in parallel
    /// when `parallel` (a solve that has the machine to itself); each row is summed in the same
    /// order either way, so the two are bitwise equal.
    pub fn apply_pair(
        [pp, pn, nn]: [&Self; 3],
        [xp, xn]: [&[f64]; 2],
        [yp, yn]: [&mut [f64]; 2],
        parallel: bool,
    ) {
        debug_assert!(std::ptr::eq(pp.base, pn.base) && std::ptr::eq(pp.base, nn.base));
        if let Some(st) = pp.stencils {
            let m = [&pp.mobility[..], &pn.mobility[..], &nn.mobility[..]];
            let sm = [pp, pn, nn].map(|op| &op.stencil_mobility[..]);
            assert!(
                sm.iter().all(|s| s.len() == xp.len()),
                "the product's entries are made by `for_pair_product`"
            );
            return st.apply_pair(m, sm, [xp, xn], [yp, yn], parallel);
        }
        let (offsets, cols) = (pp.base.row_offsets(), pp.base.col_indices());
        let (a, b, c) = (&pp.values[..], &pn.values[..], &nn.values[..]);
        const ROWS: usize = 512;
        let rows = |block: usize, (yp, yn): (&mut [f64], &mut [f64])| {
            for k in 0..yp.len() {
                let i = block * ROWS + k;
                let (pi, ni) = (xp[i], xn[i]);
                let (mut sp, mut sn) = (0.0, 0.0);
                for q in offsets[i]..offsets[i + 1] {
                    let j = cols[q];
                    let (dp, dn) = (xp[j] - pi, xn[j] - ni);
                    sp += a[q] * dp + b[q] * dn;
                    sn += b[q] * dp + c[q] * dn;
                }
                yp[k] = sp;
                yn[k] = sn;
            }
        };
        if parallel {
            yp.par_chunks_mut(ROWS)
                .zip(yn.par_chunks_mut(ROWS))
                .enumerate()
                .for_each(|(block, y)| rows(block, y));
        } else {
            rows(0, (yp, yn));
        }
    }

    /// `y = L_M x`, summed over differences `x_j − x_i` (exactly zero on a constant x).
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        let (offsets, cols, vals) = (
            self.base.row_offsets(),
            self.base.col_indices(),
            &self.values[..],
        );
        const ROWS: usize = 512;
        y.par_chunks_mut(ROWS).enumerate().for_each(|(b, chunk)| {
            for (k, yi) in chunk.iter_mut().enumerate() {
                let i = b * ROWS + k;
                let xi = x[i];
                let mut s = 0.0;
                for p in offsets[i]..offsets[i + 1] {
                    s += vals[p] * (x[cols[p]] - xi);
                }
                *yi = s;
            }
        });
    }
}

/// Bytes a scene of `n` particles in `dim` dimensions needs: its vectors (about 64 per particle)
/// and positions; the
/// neighbour lists unless the operator is built as layer stencils (`layered`); the CSR operator
/// where it is `stored`; and, when the implicit scheme's solver `factorises`, the squared
/// operator (2^dim × the pattern of L) and a sparse factor (fill-in of a nested dissection, about
/// 8× L²; more in 3D, so a lower bound there). The transform solvers need no factor.
pub(crate) fn memory_estimate(
    n: f64,
    neighbours: f64,
    dim: usize,
    layered: bool,
    stored: bool,
    factorises: bool,
) -> f64 {
    let pairs = n * neighbours;
    let lists = if layered { 0.0 } else { pairs * (4.0 + 24.0) };
    let matrix = if stored { (pairs + n) * 12.0 } else { 0.0 };
    // The vectors of the schemes, solvers and output: measured peaks are about 650 bytes per
    // particle at 64³ and 410 at 128³ (results/bench.md), of which positions take 24.
    let base = lists + matrix + n * 8.0 * 64.0 + n * 24.0;
    if factorises {
        base + 9.0 * f64::from(1u32 << dim) * (pairs + n) * 12.0
    } else {
        base
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Boundary, Lattice};
    use crate::kernel::QuinticSpline;
    use crate::neighbors::search;

    fn periodic(n: usize, support: f64) -> (Lattice, Laplacian, Stencil) {
        let lat = Lattice::new(vec![n, n], 1.0, vec![Boundary::Periodic; 2]);
        let k = QuinticSpline::with_support(support, 2);
        let pos = lat.positions();
        let nl = search(&lat, &pos, k.support_radius());
        let vol = vec![1.0; lat.len()];
        let m = assemble_laplacian(&nl, &k, &vol, None);
        let st = Stencil::lattice(&k, 1.0, 2);
        let lap = Laplacian::new(m, Some([n, n]));
        assert!(lap.has_fast_path());
        (lat, lap, st)
    }

    #[test]
    fn mobility_operator_is_m_l_for_a_constant_and_conserves_for_a_variable_m() {
        let lat = Lattice::new(vec![20, 16], 1.0, vec![Boundary::FreeSurface; 2]);
        let k = QuinticSpline::with_support(3.1, 2);
        let nl = search(&lat, &lat.positions(), k.support_radius());
        let vol: Vec<f64> = (0..lat.len())
            .map(|i| 0.9 + 0.2 * ((i * 37) % 11) as f64 / 11.0)
            .collect();
        let lap = Laplacian::new(assemble_laplacian(&nl, &k, &vol, None), None);
        let x: Vec<f64> = (0..lat.len())
            .map(|i| ((i * 7919) % 1013) as f64 / 1013.0)
            .collect();
        let mut op = MobilityLaplacian::new(&lap);
        op.refresh(&x, |_| 0.7);
        let (mut a, mut b) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        op.apply(&x, &mut a);
        lap.apply(&x, &mut b);
        let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(a
            .iter()
            .zip(&b)
            .all(|(a, b)| (a - 0.7 * b).abs() < 1e-13 * scale));
        op.refresh(&x, |c| c * (1.0 - c));
        op.apply(&x, &mut a);
        let total: f64 = a.iter().zip(&vol).map(|(a, v)| a * v).sum();
        let size: f64 = a.iter().zip(&vol).map(|(a, v)| (a * v).abs()).sum();
        assert!(total.abs() < 1e-14 * size, "Σ V L_M x = {total} of {size}");
    }

    /// The one-pass product of two fields equals the four products it replaces, through the CSR
    /// pattern (free surfaces all round) and through the layer stencils (periodic along x, with
    /// Shepard-like volumes varying by layer); its parallel rows (several blocks here) are bitwise
    /// its serial ones; the diagonals its entries give without pair weights are those with.
    #[test]
    fn pair_product_equals_the_four_products() {
        for (boundary, layered) in [
            ([Boundary::FreeSurface; 2], false),
            ([Boundary::Periodic, Boundary::FreeSurface], true),
        ] {
            let (nx, ny) = (40, 30);
            let lat = Lattice::new(vec![nx, ny], 1.0, boundary.to_vec());
            let k = QuinticSpline::with_support(3.1, 2);
            let nl = search(&lat, &lat.positions(), k.support_radius());
            let n = lat.len();
            let vol: Vec<f64> = (0..n).map(|i| 0.9 + 0.02 * (i / nx % 11) as f64).collect();
            let m = assemble_laplacian(&nl, &k, &vol, None);
            let lap = Laplacian::new(m, layered.then_some([nx, ny]));
            assert_eq!(lap.has_fast_path(), layered);
            let f = |i: usize, a: usize| ((i * (31 + a) + 7 * a) % 97) as f64 / 97.0;
            // The product's entries, and the plain operators of the same M (with pair weights).
            let mut ops = [0, 1, 2].map(|_| MobilityLaplacian::for_pair_product(&lap));
            let mut plain = [0, 1, 2].map(|_| MobilityLaplacian::new(&lap));
            for (a, (op, plain)) in ops.iter_mut().zip(&mut plain).enumerate() {
                let m: Vec<f64> = (0..n)
                    .map(|i| f(i, a) - if a == 1 { 0.5 } else { 0.0 })
                    .collect();
                op.refresh(&m, |m| m);
                plain.refresh(&m, |m| m);
            }
            let (xp, xn): (Vec<f64>, Vec<f64>) = (0..n).map(|i| (f(i, 3), f(i, 4))).unzip();
            let (mut yp, mut yn) = (vec![0.0; n], vec![0.0; n]);
            let pair = [&ops[0], &ops[1], &ops[2]];
            MobilityLaplacian::apply_pair(pair, [&xp, &xn], [&mut yp, &mut yn], false);
            let (mut zp, mut zn) = (vec![0.0; n], vec![0.0; n]);
            MobilityLaplacian::apply_pair(pair, [&xp, &xn], [&mut zp, &mut zn], true);
            assert!(zp.iter().zip(&yp).all(|(z, y)| z.to_bits() == y.to_bits()));
            assert!(zn.iter().zip(&yn).all(|(z, y)| z.to_bits() == y.to_bits()));
            let mut t = [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]];
            plain[0].apply_serial(&xp, &mut t[0]);
            plain[1].apply_serial(&xn, &mut t[1]);
            plain[1].apply_serial(&xp, &mut t[2]);
            plain[2].apply_serial(&xn, &mut t[3]);
            let scale = t.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
            for i in 0..n {
                assert!((yp[i] - t[0][i] - t[1][i]).abs() < 1e-14 * scale, "row {i}");
                assert!((yn[i] - t[2][i] - t[3][i]).abs() < 1e-14 * scale, "row {i}");
            }
            // On stencils the diagonals come from M alone: those of the stored pair weights.
            let (mut k, mut kk) = (vec![0.0; n], vec![0.0; n]);
            lap.unit_diagonals(&mut k, &mut kk);
            let d = |op: &MobilityLaplacian| {
                let (mut km, mut kmk) = (vec![0.0; n], vec![0.0; n]);
                op.diagonals(&k, &mut km, &mut kmk);
                [km, kmk]
            };
            let (got, expected) = (d(&ops[0]), d(&plain[0]));
            for (g, e) in got.iter().zip(&expected) {
                let scale = e.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(scale > 0.0);
                for i in 0..n {
                    assert!(
                        (g[i] - e[i]).abs() < 1e-14 * scale,
                        "diagonal {i}: {} {}",
                        g[i],
                        e[i]
                    );
                }
            }
        }
    }

    #[test]
    fn zero_on_constants() {
        for support in [3.1, 9.3] {
            let (lat, lap, _) = periodic(40, support);
            let x = vec![0.37; lat.len()];
            let mut y = vec![1.0; lat.len()];
            lap.apply_csr(&x, &mut y);
            let diag = lap.matrix().get_entry(0, 0).unwrap().into_value().abs();
            assert!(
                y.iter().all(|v| v.abs() < 1e-14 * diag),
                "support {support}"
            );
        }
    }

    #[test]
    fn cosine_modes_are_eigenvectors_with_the_stencil_symbol() {
        let n = 40;
        let (lat, lap, _) = periodic(n, 3.1);
        let kern = QuinticSpline::with_support(3.1, 2);
        for (mx, my) in [(1, 0), (3, 2), (20, 20), (7, 13)] {
            let k = [
                2.0 * std::f64::consts::PI * mx as f64 / n as f64,
                2.0 * std::f64::consts::PI * my as f64 / n as f64,
            ];
            // λ(k) summed directly over the stencil, independently of the assembly.
            let mut lambda = 0.0;
            for dy in -4i32..=4 {
                for dx in -4i32..=4 {
                    let r = ((dx * dx + dy * dy) as f64).sqrt();
                    if r > 0.0 && r < 3.1 {
                        let w = 2.0 * kern.dw_dr(r) / r;
                        lambda += w * (1.0 - (k[0] * dx as f64 + k[1] * dy as f64).cos());
                    }
                }
            }
            let x: Vec<f64> = (0..lat.len())
                .map(|i| {
                    let p = lat.position(i);
                    (k[0] * p[0] + k[1] * p[1]).cos()
                })
                .collect();
            let mut y = vec![0.0; x.len()];
            lap.apply_csr(&x, &mut y);
            for i in 0..x.len() {
                assert!(
                    (y[i] - lambda * x[i]).abs() < 1e-12,
                    "mode ({mx},{my}) particle {i}"
                );
            }
        }
    }

    #[test]
    fn reference_symbol_values() {
        let st = Stencil::lattice(&QuinticSpline::with_support(3.1, 2), 1.0, 2);
        assert_eq!(st.len(), 28);
        let pi = std::f64::consts::PI;
        assert!(
            (st.symbol([pi, pi, 0.0]) + 3.610319).abs() < 1e-6,
            "{}",
            st.symbol([pi, pi, 0.0])
        );
        let k = 0.05;
        assert!((st.symbol([k, 0.0, 0.0]) / (-k * k) - 1.0).abs() < 1e-3);
        assert!((st.symbol([k / 2f64.sqrt(), k / 2f64.sqrt(), 0.0]) / (-k * k) - 1.0).abs() < 1e-3);

        let wide = Stencil::lattice(&QuinticSpline::new(3.1, 2), 1.0, 2);
        assert_eq!(wide.len(), 276);
        let mut min = 0.0f64;
        let m = 200;
        for a in 0..=m {
            for b in 0..=a {
                min =
                    min.min(wide.symbol([pi * a as f64 / m as f64, pi * b as f64 / m as f64, 0.0]));
            }
        }
        assert!((min + 0.402293).abs() < 2e-5, "wide minimum {min}");
        // The wide kernel's O((k h)²) correction is larger: h = 3.1 gives about 1 % at k = 0.05.
        let ratio = wide.symbol([k, 0.0, 0.0]) / (-k * k);
        assert!((ratio - 1.0).abs() < 2e-2, "wide ratio {ratio}");
    }

    #[test]
    fn row_stencils_hold_on_a_strip_and_are_refused_where_x_is_bounded() {
        let build = |b: [Boundary; 2]| {
            let lat = Lattice::new(vec![24, 18], 1.0, b.to_vec());
            let k = QuinticSpline::with_support(3.1, 2);
            let nl = search(&lat, &lat.positions(), k.support_radius());
            let m = assemble_laplacian(&nl, &k, &vec![1.0; lat.len()], None);
            Laplacian::new(m, Some([24, 18]))
        };
        let strip = build([Boundary::Periodic, Boundary::FreeSurface]);
        assert!(strip.has_fast_path());
        let x: Vec<f64> = (0..strip.len())
            .map(|i| ((i * 7919) % 1013) as f64 / 1013.0)
            .collect();
        let (mut a, mut b) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        strip.apply(&x, &mut a);
        strip.apply_csr(&x, &mut b);
        let err = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-13, "strip fast path differs by {err}");
        assert!(!build([Boundary::FreeSurface, Boundary::Periodic]).has_fast_path());
        assert!(!build([Boundary::FreeSurface, Boundary::FreeSurface]).has_fast_path());
    }

    #[test]
    fn fast_periodic_product_equals_csr() {
        for support in [3.1, 9.3] {
            let (lat, lap, _) = periodic(30, support);
            let x: Vec<f64> = (0..lat.len())
                .map(|i| ((i * 7919) % 1013) as f64 / 1013.0)
                .collect();
            let (mut a, mut b, mut c) =
                (vec![0.0; x.len()], vec![0.0; x.len()], vec![0.0; x.len()]);
            lap.apply(&x, &mut a);
            lap.apply_csr(&x, &mut b);
            lap.apply_csr_serial(&x, &mut c);
            for i in 0..x.len() {
                assert!(
                    (a[i] - b[i]).abs() < 1e-13 && b[i] == c[i],
                    "support {support}, i {i}"
                );
            }
        }
    }

    #[test]
    fn lattice_partition_of_unity() {
        for (support, expected) in [(3.1, 1.0000997), (9.3, 0.9999998)] {
            let k = QuinticSpline::with_support(support, 2);
            let lat = Lattice::new(vec![30, 30], 1.0, vec![Boundary::Periodic; 2]);
            let pos = lat.positions();
            let nl = search(&lat, &pos, k.support_radius());
            let sum = summation_density(&nl, &k, &vec![1.0; lat.len()])[0];
            assert!(
                (sum - expected).abs() < 1e-7,
                "support {support}: Σ V W = {sum}"
            );
        }
    }

    #[test]
    fn shepard_density_is_exact_at_edges_where_summation_is_not() {
        let lat = Lattice::new(vec![20, 20], 1.0, vec![Boundary::FreeSurface; 2]);
        let k = QuinticSpline::with_support(3.1, 2);
        let pos = lat.positions();
        let nl = search(&lat, &pos, k.support_radius());
        let (m, v) = (vec![1.0; lat.len()], vec![1.0; lat.len()]);
        let rho_s = shepard_density(&nl, &k, &m, &v);
        let rho = summation_density(&nl, &k, &m);
        assert!(rho_s.iter().all(|r| (r - 1.0).abs() < 1e-14));
        let centre = 10 + 20 * 10;
        let edge = 10;
        let corner = 0;
        assert!((rho[centre] - 1.0).abs() < 2e-4);
        // The edge particle keeps its own row and half the plane; the corner a quarter.
        assert!(rho[edge] < 0.8 && rho[edge] > 0.5, "edge {}", rho[edge]);
        assert!(rho[corner] < rho[edge]);
    }
}
