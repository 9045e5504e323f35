//! Sparse solvers for `A = I − a L + b L²`, with `L` the SPH Laplacian in CSR form.
//!
//! * [`Direct`]: L² and the pattern of A are built once, the symbolic factorisation (faer sparse
//!   Cholesky when L is symmetric, else sparse LU) is done once, and `prepare` only refactorises
//!   numerically; the last few numeric factorisations are kept, keyed by the exact bits of (a, b).
//! * [`Cg`]: matrix-free Jacobi-preconditioned conjugate gradients (two CSR products per
//!   iteration, L² is never formed), through the one CG loop (`pcg::iterate`). Needs a
//!   symmetric L.
//!
//! Both borrow the scene's matrix (nalgebra-sparse's CSR) and multiply by it with the operators'
//! product (`operators::csr_rows`).
//!
//! Both solvers check the true relative residual `‖A x − r‖₂ / ‖r‖₂` after every solve, computed
//! with products by L (`x − a L x + b L (L x)`), not with the assembled A.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::lu::{
    factorize_symbolic_lu, LuRef, LuSymbolicParams, NumericLu, SymbolicLu,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;

use super::pcg::{iterate, Next, Steps};
use super::{LinearSolver, SolveError, SolveStats};
use crate::operators::csr_rows;

/// Relative tolerance on ‖L − Lᵀ‖ (entrywise, relative to max |L_ij|) for L to count as symmetric.
const SYMMETRY_TOL: f64 = 1e-12;
/// `Direct::solve` fails if the relative residual exceeds this.
const DIRECT_RESIDUAL_TOL: f64 = 1e-8;
/// Number of numeric factorisations `Direct` keeps by default.
const DEFAULT_CACHE: usize = 8;
/// Matrix–vector products use rayon from this many rows on.
const PAR_MIN_ROWS: usize = 20_000;
/// Entries per partial sum in dot products. The partial sums are added in index order, so the
/// result does not depend on whether (or on how many threads) rayon is used.
const DOT_CHUNK: usize = 4096;

// ---------------------------------------------------------------------------------------------
// CSR helpers: L is the scene's own matrix (nalgebra-sparse's CSR), borrowed, and its product
// is the operators' (`operators::csr_rows`).
// ---------------------------------------------------------------------------------------------

/// L checked for what the solvers need: square, not empty, every entry finite.
fn checked(l: &CsrMatrix<f64>) -> Result<&CsrMatrix<f64>, SolveError> {
    let n = l.nrows();
    if l.ncols() != n {
        return Err(SolveError::Unfit(format!(
            "the Laplacian must be square, got {}×{}",
            n,
            l.ncols()
        )));
    }
    if n == 0 {
        return Err(SolveError::Unfit(
            "the Laplacian is empty (no particles)".into(),
        ));
    }
    if let Some(k) = l.values().iter().position(|v| !v.is_finite()) {
        return Err(SolveError::NonFinite(format!(
            "the Laplacian has a non-finite entry at storage index {k}"
        )));
    }
    Ok(l)
}

/// Row i of L: its (sorted) column indices and its values.
#[inline]
fn row(l: &CsrMatrix<f64>, i: usize) -> (&[usize], &[f64]) {
    let offsets = l.row_offsets();
    let (s, e) = (offsets[i], offsets[i + 1]);
    (&l.col_indices()[s..e], &l.values()[s..e])
}

/// L_ij, or 0 if (i, j) is not stored (column indices are sorted).
fn get(l: &CsrMatrix<f64>, i: usize, j: usize) -> f64 {
    let (c, v) = row(l, i);
    match c.binary_search(&j) {
        Ok(k) => v[k],
        Err(_) => 0.0,
    }
}

fn diag(l: &CsrMatrix<f64>) -> Vec<f64> {
    (0..l.nrows()).map(|i| get(l, i, i)).collect()
}

/// diag(L²)_i = Σ_j L_ij L_ji.
fn diag_of_square(l: &CsrMatrix<f64>) -> Vec<f64> {
    (0..l.nrows())
        .map(|i| {
            let (c, v) = row(l, i);
            c.iter().zip(v).map(|(&j, &lij)| lij * get(l, j, i)).sum()
        })
        .collect()
}

/// Whether |L_ij − L_ji| ≤ 1e-12 max|L| for all i, j (a missing entry counts as 0).
fn is_symmetric(l: &CsrMatrix<f64>) -> bool {
    let scale = l.values().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = SYMMETRY_TOL * scale;
    (0..l.nrows()).all(|i| {
        let (c, v) = row(l, i);
        c.iter()
            .zip(v)
            .all(|(&j, &lij)| j == i || (lij - get(l, j, i)).abs() <= tol)
    })
}

/// Deterministic dot product: fixed-size chunks, partial sums added in order.
fn dot(x: &[f64], y: &[f64], partials: &mut [f64], parallel: bool) -> f64 {
    debug_assert_eq!(x.len(), y.len());
    debug_assert!(partials.len() * DOT_CHUNK >= x.len());
    let chunk = |c: usize| -> f64 {
        let s = c * DOT_CHUNK;
        let e = (s + DOT_CHUNK).min(x.len());
        let mut acc = 0.0;
        for i in s..e {
            acc += x[i] * y[i];
        }
        acc
    };
    let m = x.len().div_ceil(DOT_CHUNK);
    let partials = &mut partials[..m];
    if parallel {
        partials
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, p)| *p = chunk(c));
    } else {
        for (c, p) in partials.iter_mut().enumerate() {
            *p = chunk(c);
        }
    }
    partials.iter().sum()
}

fn check_lengths(n: usize, rhs: &[f64], x: &[f64]) -> Result<(), SolveError> {
    if rhs.len() != n || x.len() != n {
        return Err(SolveError::Misuse(format!(
            "length mismatch: system has {n} unknowns, rhs has {}, x has {}",
            rhs.len(),
            x.len()
        )));
    }
    Ok(())
}

fn check_coefficients(a: f64, b: f64) -> Result<(), SolveError> {
    if !a.is_finite() || !b.is_finite() {
        return Err(SolveError::NonFinite(format!(
            "non-finite system coefficients a = {a}, b = {b}"
        )));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Direct
// ---------------------------------------------------------------------------------------------

enum Symbolic {
    Llt(SymbolicCholesky<usize>),
    Lu(SymbolicLu<usize>),
}

enum Numeric {
    Llt(Vec<f64>),
    Lu(Box<NumericLu<usize, f64>>),
}

struct CacheEntry {
    /// (a.to_bits(), b.to_bits())
    key: (u64, u64),
    last_used: u64,
    numeric: Numeric,
}

/// Sparse direct solver: faer supernodal/simplicial Cholesky (symmetric L) or LU (otherwise).
///
/// Internally A is stored in CSR; faer reads those arrays as the CSC matrix Aᵀ. For Cholesky
/// only one triangle is read (A is symmetric to 1e-12 then); for LU, Aᵀ is factorised and the
/// transposed solve gives A x = r.
pub struct Direct<'l> {
    l: &'l CsrMatrix<f64>,
    symmetric: bool,
    /// Pattern of A (= pattern of L² ∪ L ∪ I), CSR read as CSC.
    pattern: SymbolicSparseColMat<usize>,
    /// L² on A's pattern.
    l2_val: Vec<f64>,
    /// For each stored entry of L, its index in A's pattern.
    l_pos: Vec<usize>,
    /// For each row, the index of the diagonal in A's pattern.
    diag_pos: Vec<usize>,
    /// A's values for the (a, b) being factorised.
    a_val: Vec<f64>,
    symbolic: Symbolic,
    cache: Vec<CacheEntry>,
    cache_capacity: usize,
    current: Option<usize>,
    clock: u64,
    factorisations: u64,
    par: Par,
    mem: MemBuffer,
    lx: Vec<f64>,
    llx: Vec<f64>,
    partials: Vec<f64>,
    parallel_matvec: bool,
}

impl<'l> Direct<'l> {
    /// Builds L², the pattern of A and the symbolic factorisation (all once): Cholesky if L is
    /// symmetric to 1e-12 relative to its largest entry, else LU.
    pub fn new(l: &'l CsrMatrix<f64>) -> Result<Direct<'l>, SolveError> {
        Self::build(l, false)
    }

    /// As [`Direct::new`] but always uses sparse LU, even for a symmetric L (a fallback should
    /// faer's supernodal Cholesky ever fail the residual check).
    #[cfg(test)]
    pub(crate) fn new_lu(l: &'l CsrMatrix<f64>) -> Result<Direct<'l>, SolveError> {
        Self::build(l, true)
    }

    fn build(l: &'l CsrMatrix<f64>, force_lu: bool) -> Result<Direct<'l>, SolveError> {
        let l = checked(l)?;
        let n = l.nrows();
        let symmetric = !force_lu && is_symmetric(l);

        // L² by rows (Gustavson), with the pattern of L and the diagonal merged in.
        let mut row_ptr = Vec::with_capacity(n + 1);
        row_ptr.push(0usize);
        let mut cols: Vec<usize> = Vec::with_capacity(l.nnz() * 4);
        let mut l2_val: Vec<f64> = Vec::with_capacity(l.nnz() * 4);
        let mut acc = vec![0.0f64; n];
        let mut mark = vec![usize::MAX; n];
        let mut row_cols: Vec<usize> = Vec::new();
        for i in 0..n {
            row_cols.clear();
            mark[i] = i;
            acc[i] = 0.0;
            row_cols.push(i);
            let (ci, vi) = row(l, i);
            for (&k, &lik) in ci.iter().zip(vi) {
                if mark[k] != i {
                    mark[k] = i;
                    acc[k] = 0.0;
                    row_cols.push(k);
                }
                let (ck, vk) = row(l, k);
                for (&j, &lkj) in ck.iter().zip(vk) {
                    if mark[j] != i {
                        mark[j] = i;
                        acc[j] = 0.0;
                        row_cols.push(j);
                    }
                    acc[j] += lik * lkj;
                }
            }
            row_cols.sort_unstable();
            for &j in &row_cols {
                cols.push(j);
                l2_val.push(acc[j]);
            }
            row_ptr.push(cols.len());
        }
        let nnz = cols.len();

        let mut l_pos = Vec::with_capacity(l.nnz());
        let mut diag_pos = Vec::with_capacity(n);
        for i in 0..n {
            let arow = &cols[row_ptr[i]..row_ptr[i + 1]];
            let find =
                |j: usize| row_ptr[i] + arow.binary_search(&j).expect("pattern of A contains L");
            diag_pos.push(find(i));
            for &j in row(l, i).0 {
                l_pos.push(find(j));
            }
        }

        let pattern = SymbolicSparseColMat::<usize>::new_checked(n, n, row_ptr, None, cols);
        let symbolic = if symmetric {
            Symbolic::Llt(
                factorize_symbolic_cholesky(
                    pattern.as_ref(),
                    Side::Lower,
                    SymmetricOrdering::Amd,
                    CholeskySymbolicParams::default(),
                )
                .map_err(|e| {
                    SolveError::Breakdown(format!(
                        "sparse Cholesky symbolic factorisation failed: {e:?}"
                    ))
                })?,
            )
        } else {
            Symbolic::Lu(
                factorize_symbolic_lu(pattern.as_ref(), LuSymbolicParams::default()).map_err(
                    |e| {
                        SolveError::Breakdown(format!(
                            "sparse LU symbolic factorisation failed: {e:?}"
                        ))
                    },
                )?,
            )
        };

        let par = Par::Seq;
        let mem = MemBuffer::try_new(Self::scratch(&symbolic, par)).map_err(|_| {
            SolveError::Unfit("out of memory for the factorisation workspace".into())
        })?;
        Ok(Direct {
            symmetric,
            pattern,
            l2_val,
            l_pos,
            diag_pos,
            a_val: vec![0.0; nnz],
            symbolic,
            cache: Vec::with_capacity(DEFAULT_CACHE),
            cache_capacity: DEFAULT_CACHE,
            current: None,
            clock: 0,
            factorisations: 0,
            par,
            mem,
            lx: vec![0.0; n],
            llx: vec![0.0; n],
            partials: vec![0.0; n.div_ceil(DOT_CHUNK)],
            parallel_matvec: n >= PAR_MIN_ROWS,
            l,
        })
    }

    fn scratch(symbolic: &Symbolic, par: Par) -> StackReq {
        match symbolic {
            Symbolic::Llt(s) => StackReq::or(
                s.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
                s.solve_in_place_scratch::<f64>(1, par),
            ),
            Symbolic::Lu(s) => StackReq::or(
                s.factorize_numeric_lu_scratch::<f64>(par, Default::default()),
                s.solve_transpose_in_place_scratch::<f64>(1, par),
            ),
        }
    }

    /// Whether L was found symmetric (to 1e-12 relative), i.e. Cholesky is used rather than LU
    /// (always false for [`Direct::new_lu`]).
    #[cfg(test)]
    pub(crate) fn symmetric(&self) -> bool {
        self.symmetric
    }

    /// Number of numeric factorisations run so far (cache hits do not count).
    #[cfg(test)]
    pub(crate) fn factorisations(&self) -> u64 {
        self.factorisations
    }

    /// Number of stored entries of A (pattern of L² ∪ I).
    #[cfg(test)]
    pub(crate) fn nnz(&self) -> usize {
        self.a_val.len()
    }

    /// Number of f64 values in one numeric Cholesky factor (each cached factorisation holds one;
    /// 39 M, i.e. 313 MB, for the 150×300 lattice). `None` for LU, whose size faer does not expose.
    #[cfg(test)]
    pub(crate) fn factor_len(&self) -> Option<usize> {
        match &self.symbolic {
            Symbolic::Llt(s) => Some(s.len_val()),
            Symbolic::Lu(_) => None,
        }
    }

    /// How many numeric factorisations to keep (default 8, at least 1). Shrinking drops the least
    /// recently used ones. Memory is capacity × [`Direct::factor_len`] × 8 bytes.
    #[cfg(test)]
    pub(crate) fn set_cache_capacity(&mut self, capacity: usize) {
        self.cache_capacity = capacity.max(1);
        while self.cache.len() > self.cache_capacity {
            let lru = self.lru_slot();
            self.remove_slot(lru);
        }
    }

    /// Parallelism of faer's numeric factorisation and triangular solves (default `Par::Seq`).
    /// Clears the factorisation cache. faer 0.24's parallel supernodal Cholesky has a reported
    /// accuracy problem on large systems; the residual check in `solve` would catch it.
    #[cfg(test)]
    pub(crate) fn set_parallelism(&mut self, par: Par) -> Result<(), SolveError> {
        self.mem = MemBuffer::try_new(Self::scratch(&self.symbolic, par)).map_err(|_| {
            SolveError::Unfit("out of memory for the factorisation workspace".into())
        })?;
        self.par = par;
        self.cache.clear();
        self.current = None;
        Ok(())
    }

    fn lru_slot(&self) -> usize {
        (0..self.cache.len())
            .min_by_key(|&k| self.cache[k].last_used)
            .expect("cache is not empty")
    }

    fn remove_slot(&mut self, k: usize) -> CacheEntry {
        let last = self.cache.len() - 1;
        let entry = self.cache.swap_remove(k);
        self.current = match self.current {
            Some(c) if c == k => None,
            Some(c) if c == last => Some(k),
            c => c,
        };
        entry
    }

    fn fill(&mut self, a: f64, b: f64) {
        for (v, &l2) in self.a_val.iter_mut().zip(&self.l2_val) {
            *v = b * l2;
        }
        for (&p, &lij) in self.l_pos.iter().zip(self.l.values()) {
            self.a_val[p] -= a * lij;
        }
        for &p in &self.diag_pos {
            self.a_val[p] += 1.0;
        }
    }
}

impl std::fmt::Debug for Direct<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Direct")
            .field("n", &self.l.nrows())
            .field("nnz", &self.a_val.len())
            .field("symmetric", &self.symmetric)
            .field("cached", &self.cache.len())
            .field("cache_capacity", &self.cache_capacity)
            .field("factorisations", &self.factorisations)
            .field("par", &self.par)
            .finish()
    }
}

impl LinearSolver for Direct<'_> {
    fn prepare(&mut self, a: f64, b: f64) -> Result<(), SolveError> {
        check_coefficients(a, b)?;
        let key = (a.to_bits(), b.to_bits());
        self.clock += 1;
        if let Some(k) = self.cache.iter().position(|e| e.key == key) {
            self.cache[k].last_used = self.clock;
            self.current = Some(k);
            return Ok(());
        }

        // Miss: reuse the storage of the least recently used entry if the cache is full.
        let recycled = if self.cache.len() >= self.cache_capacity {
            let lru = self.lru_slot();
            Some(self.remove_slot(lru).numeric)
        } else {
            None
        };
        self.current = None;
        self.fill(a, b);
        let mat = SparseColMatRef::new(self.pattern.as_ref(), &self.a_val);
        let stack = MemStack::new(&mut self.mem);
        self.factorisations += 1;
        let numeric = match &self.symbolic {
            Symbolic::Llt(s) => {
                let mut values = match recycled {
                    Some(Numeric::Llt(v)) => v,
                    _ => Vec::new(),
                };
                values.resize(s.len_val(), 0.0);
                s.factorize_numeric_llt::<f64>(
                    &mut values,
                    mat,
                    Side::Lower,
                    LltRegularization::default(),
                    self.par,
                    stack,
                    Default::default(),
                )
                .map_err(|e| {
                    SolveError::Breakdown(format!("sparse Cholesky failed for a = {a:e}, b = {b:e} (A not positive definite?): {e:?}"))
                })?;
                Numeric::Llt(values)
            }
            Symbolic::Lu(s) => {
                let mut lu = match recycled {
                    Some(Numeric::Lu(lu)) => lu,
                    _ => Box::new(NumericLu::new()),
                };
                s.factorize_numeric_lu::<f64>(&mut *lu, mat, self.par, stack, Default::default())
                    .map_err(|e| {
                        SolveError::Breakdown(format!(
                            "sparse LU failed for a = {a:e}, b = {b:e}: {e:?}"
                        ))
                    })?;
                Numeric::Lu(lu)
            }
        };
        self.cache.push(CacheEntry {
            key,
            last_used: self.clock,
            numeric,
        });
        self.current = Some(self.cache.len() - 1);
        Ok(())
    }

    fn solve(&mut self, rhs: &[f64], x: &mut [f64]) -> Result<SolveStats, SolveError> {
        let n = self.l.nrows();
        check_lengths(n, rhs, x)?;
        let k = self.current.ok_or_else(|| {
            SolveError::Misuse("Direct::solve called before a successful prepare".into())
        })?;
        let entry = &self.cache[k];
        let (a, b) = (f64::from_bits(entry.key.0), f64::from_bits(entry.key.1));

        x.copy_from_slice(rhs);
        {
            let xm = MatMut::from_column_major_slice_mut(&mut *x, n, 1);
            let stack = MemStack::new(&mut self.mem);
            match (&self.symbolic, &entry.numeric) {
                (Symbolic::Llt(s), Numeric::Llt(v)) => {
                    LltRef::new(s, v).solve_in_place_with_conj(Conj::No, xm, self.par, stack)
                }
                (Symbolic::Lu(s), Numeric::Lu(lu)) => LuRef::new_unchecked(s, lu)
                    .solve_transpose_in_place_with_conj(Conj::No, xm, self.par, stack),
                _ => unreachable!("numeric factorisation does not match the symbolic one"),
            }
        }

        // Residual with products by L: r = x − a L x + b L (L x) − rhs (stored in llx).
        let par = self.parallel_matvec;
        csr_rows(self.l, x, &mut self.lx, par, |_, s| s);
        let lx = &self.lx;
        csr_rows(self.l, lx, &mut self.llx, par, |i, s| {
            x[i] - a * lx[i] + b * s - rhs[i]
        });
        let rnorm = dot(&self.llx, &self.llx, &mut self.partials, par).sqrt();
        let bnorm = dot(rhs, rhs, &mut self.partials, par).sqrt();
        let residual = if bnorm > 0.0 { rnorm / bnorm } else { rnorm };
        if residual.is_nan() || residual > DIRECT_RESIDUAL_TOL {
            return Err(SolveError::Inaccurate(format!(
                "direct solve residual check failed: ‖Ax − r‖/‖r‖ = {residual:e} > {DIRECT_RESIDUAL_TOL:e} \
                 (a = {a:e}, b = {b:e}, {})",
                if self.symmetric { "Cholesky" } else { "LU" }
            )));
        }
        Ok(SolveStats {
            iterations: 1,
            residual,
        })
    }

    fn name(&self) -> &'static str {
        if self.symmetric {
            "sparse-cholesky"
        } else {
            "sparse-lu"
        }
    }
}

// ---------------------------------------------------------------------------------------------
// CG
// ---------------------------------------------------------------------------------------------

/// Matrix-free Jacobi-preconditioned conjugate gradients for symmetric L.
#[derive(Debug)]
pub struct Cg<'l> {
    l: &'l CsrMatrix<f64>,
    tol: f64,
    max_iterations: usize,
    diag_l: Vec<f64>,
    diag_l2: Vec<f64>,
    inv_diag: Vec<f64>,
    a: f64,
    b: f64,
    prepared: bool,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    t: Vec<f64>,
    partials: Vec<f64>,
    parallel: bool,
}

impl<'l> Cg<'l> {
    /// `tol`: stop when ‖r‖/‖rhs‖ < tol (checked on the true residual); `max_iterations`: fail
    /// after this many iterations.
    pub fn new(
        l: &'l CsrMatrix<f64>,
        tol: f64,
        max_iterations: usize,
    ) -> Result<Cg<'l>, SolveError> {
        if !(tol > 0.0 && tol.is_finite()) {
            return Err(SolveError::Unfit(format!(
                "CG tolerance must be positive and finite, got {tol}"
            )));
        }
        if max_iterations == 0 {
            return Err(SolveError::Unfit(
                "CG max_iterations must be at least 1".into(),
            ));
        }
        let l = checked(l)?;
        if !is_symmetric(l) {
            return Err(SolveError::Unfit(
                "CG needs a symmetric Laplacian but L is not symmetric (non-uniform particle \
                        volumes?); use solver.kind = \"direct\""
                    .into(),
            ));
        }
        let n = l.nrows();
        Ok(Cg {
            tol,
            max_iterations,
            diag_l: diag(l),
            diag_l2: diag_of_square(l),
            inv_diag: vec![0.0; n],
            a: 0.0,
            b: 0.0,
            prepared: false,
            r: vec![0.0; n],
            z: vec![0.0; n],
            p: vec![0.0; n],
            q: vec![0.0; n],
            t: vec![0.0; n],
            partials: vec![0.0; n.div_ceil(DOT_CHUNK)],
            parallel: n >= PAR_MIN_ROWS,
            l,
        })
    }

    /// `q = A v`, using `t` as scratch.
    fn apply(
        l: &CsrMatrix<f64>,
        a: f64,
        b: f64,
        v: &[f64],
        t: &mut [f64],
        q: &mut [f64],
        parallel: bool,
    ) {
        csr_rows(l, v, t, parallel, |_, s| s);
        let t = &*t;
        csr_rows(l, t, q, parallel, |i, s| v[i] - a * t[i] + b * s);
    }

    /// `r = rhs − A x`; returns ‖r‖.
    fn true_residual(&mut self, rhs: &[f64], x: &[f64]) -> f64 {
        Self::apply(
            self.l,
            self.a,
            self.b,
            x,
            &mut self.t,
            &mut self.q,
            self.parallel,
        );
        for ((r, &bi), &qi) in self.r.iter_mut().zip(rhs).zip(&self.q) {
            *r = bi - qi;
        }
        dot(&self.r, &self.r, &mut self.partials, self.parallel).sqrt()
    }

    /// `z = M⁻¹ r`, `p = z`; returns r·z.
    fn restart_direction(&mut self) -> f64 {
        for i in 0..self.r.len() {
            self.z[i] = self.inv_diag[i] * self.r[i];
            self.p[i] = self.z[i];
        }
        dot(&self.r, &self.z, &mut self.partials, self.parallel)
    }
}

impl LinearSolver for Cg<'_> {
    fn prepare(&mut self, a: f64, b: f64) -> Result<(), SolveError> {
        check_coefficients(a, b)?;
        for i in 0..self.l.nrows() {
            let d = 1.0 - a * self.diag_l[i] + b * self.diag_l2[i];
            if !(d > 0.0 && d.is_finite()) {
                self.prepared = false;
                return Err(SolveError::Breakdown(format!(
                    "diagonal of A is {d:e} at row {i} for a = {a:e}, b = {b:e}: A is not positive definite"
                )));
            }
            self.inv_diag[i] = 1.0 / d;
        }
        self.a = a;
        self.b = b;
        self.prepared = true;
        Ok(())
    }

    fn solve(&mut self, rhs: &[f64], x: &mut [f64]) -> Result<SolveStats, SolveError> {
        check_lengths(self.l.nrows(), rhs, x)?;
        if !self.prepared {
            return Err(SolveError::Misuse(
                "Cg::solve called before a successful prepare".into(),
            ));
        }
        let bnorm = dot(rhs, rhs, &mut self.partials, self.parallel).sqrt();
        if bnorm == 0.0 {
            x.fill(0.0);
            return Ok(SolveStats {
                iterations: 0,
                residual: 0.0,
            });
        }
        if !bnorm.is_finite() {
            return Err(SolveError::NonFinite(
                "CG: the right-hand side is not finite".into(),
            ));
        }
        let rel = self.true_residual(rhs, x) / bnorm;
        if !rel.is_finite() {
            return Err(SolveError::NonFinite(
                "CG: the initial guess gives a non-finite residual".into(),
            ));
        }
        if rel < self.tol {
            return Ok(SolveStats {
                iterations: 0,
                residual: rel,
            });
        }
        let rz = self.restart_direction();
        let max_iterations = self.max_iterations;
        let mut steps = JacobiSteps {
            cg: self,
            rhs,
            x,
            bnorm,
            rel,
        };
        if let Some(it) = iterate(&mut steps, rz, max_iterations)? {
            return Ok(SolveStats {
                iterations: it as u64,
                residual: steps.rel,
            });
        }
        let true_rel = self.true_residual(rhs, x) / bnorm;
        Err(SolveError::Inaccurate(format!(
            "CG did not converge: {} iterations, relative residual {true_rel:e} (tolerance {:e})",
            self.max_iterations, self.tol
        )))
    }

    fn name(&self) -> &'static str {
        "cg-jacobi"
    }
}

/// One `Cg` solve in progress, as the steps of the one CG loop ([`iterate`]): the true residual
/// confirms convergence, and the directions restart from it if the recurrence drifted.
struct JacobiSteps<'c, 'l> {
    cg: &'c mut Cg<'l>,
    rhs: &'c [f64],
    x: &'c mut [f64],
    bnorm: f64,
    /// ‖r‖/‖rhs‖, as last measured.
    rel: f64,
}

impl Steps for JacobiSteps<'_, '_> {
    fn apply(&mut self) -> Result<f64, SolveError> {
        let cg = &mut *self.cg;
        let par = cg.parallel;
        Cg::apply(cg.l, cg.a, cg.b, &cg.p, &mut cg.t, &mut cg.q, par);
        Ok(dot(&cg.p, &cg.q, &mut cg.partials, par))
    }

    fn breakdown(&self, it: usize, pq: f64, rz: f64) -> Option<SolveError> {
        (pq.is_nan() || pq <= 0.0 || !rz.is_finite()).then(|| {
            SolveError::Breakdown(format!(
                "CG broke down at iteration {it} (pᵀAp = {pq:e}, residual {:e}): A is not \
                 positive definite; use solver.kind = \"direct\"",
                self.rel
            ))
        })
    }

    fn advance(&mut self, alpha: f64) {
        let cg = &mut *self.cg;
        for (((xi, ri), &pi), &qi) in self.x.iter_mut().zip(&mut cg.r).zip(&cg.p).zip(&cg.q) {
            *xi += alpha * pi;
            *ri -= alpha * qi;
        }
    }

    fn measure(&mut self, _it: usize) -> Result<Next, SolveError> {
        let cg = &mut *self.cg;
        let par = cg.parallel;
        self.rel = dot(&cg.r, &cg.r, &mut cg.partials, par).sqrt() / self.bnorm;
        if self.rel < cg.tol {
            // Confirm with the true residual; if the recurrence drifted, restart from it.
            self.rel = cg.true_residual(self.rhs, self.x) / self.bnorm;
            if self.rel < cg.tol {
                return Ok(Next::Stop);
            }
            return Ok(Next::Restart(cg.restart_direction()));
        }
        for ((zi, &di), &ri) in cg.z.iter_mut().zip(&cg.inv_diag).zip(&cg.r) {
            *zi = di * ri;
        }
        Ok(Next::Continue(dot(&cg.r, &cg.z, &mut cg.partials, par)))
    }

    fn turn(&mut self, beta: f64) {
        let cg = &mut *self.cg;
        for (pi, &zi) in cg.p.iter_mut().zip(&cg.z) {
            *pi = zi + beta * *pi;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra_sparse::CooMatrix;
    use std::f64::consts::PI;
    use std::time::Instant;

    const H: f64 = 3.1 / 3.0;

    /// Morris quintic W'(r) in 2D with h = 3.1/3.
    fn dw(r: f64) -> f64 {
        let q = r / H;
        let sigma = 7.0 / (478.0 * PI * H * H);
        let p4 = |x: f64| if x > 0.0 { x.powi(4) } else { 0.0 };
        -5.0 * sigma / H * (p4(3.0 - q) - 6.0 * p4(2.0 - q) + 15.0 * p4(1.0 - q))
    }

    /// (dx, dy, w) for the 28 lattice neighbours with 0 < r < 3.1, w = 2 W'(r)/r (< 0).
    fn stencil() -> Vec<(i64, i64, f64)> {
        let mut s = Vec::new();
        for dy in -3i64..=3 {
            for dx in -3i64..=3 {
                let r = ((dx * dx + dy * dy) as f64).sqrt();
                if r > 0.0 && r < 3.1 {
                    s.push((dx, dy, 2.0 * dw(r) / r));
                }
            }
        }
        s
    }

    /// L on an nx × ny unit lattice, node (ix, iy) ↦ ix + nx·iy; neighbours across a
    /// non-periodic side are dropped.
    fn lattice(nx: usize, ny: usize, periodic_x: bool, periodic_y: bool) -> CsrMatrix<f64> {
        let st = stencil();
        let n = nx * ny;
        let mut coo = CooMatrix::new(n, n);
        let wrap = |v: i64, m: usize, periodic: bool| -> Option<usize> {
            if periodic {
                Some(v.rem_euclid(m as i64) as usize)
            } else if v >= 0 && (v as usize) < m {
                Some(v as usize)
            } else {
                None
            }
        };
        for iy in 0..ny {
            for ix in 0..nx {
                let i = ix + nx * iy;
                let mut diag = 0.0;
                for &(dx, dy, w) in &st {
                    let (Some(jx), Some(jy)) = (
                        wrap(ix as i64 + dx, nx, periodic_x),
                        wrap(iy as i64 + dy, ny, periodic_y),
                    ) else {
                        continue;
                    };
                    coo.push(i, jx + nx * jy, -w);
                    diag += w;
                }
                coo.push(i, i, diag);
            }
        }
        CsrMatrix::from(&coo)
    }

    /// Scales row i of L by a positive factor (→ non-symmetric, still zero row sums).
    fn row_scaled(l: &CsrMatrix<f64>) -> CsrMatrix<f64> {
        let mut m = l.clone();
        for (i, mut row) in m.row_iter_mut().enumerate() {
            let f = 1.0 + 0.5 * (0.7 * i as f64).sin();
            for v in row.values_mut() {
                *v *= f;
            }
        }
        m
    }

    /// Independent reference: A x via L's triplets.
    fn apply_ref(l: &CsrMatrix<f64>, a: f64, b: f64, x: &[f64]) -> Vec<f64> {
        let mv = |v: &[f64]| {
            let mut y = vec![0.0; v.len()];
            for (i, j, &lij) in l.triplet_iter() {
                y[i] += lij * v[j];
            }
            y
        };
        let lx = mv(x);
        let llx = mv(&lx);
        (0..x.len())
            .map(|i| x[i] - a * lx[i] + b * llx[i])
            .collect()
    }

    fn norm(v: &[f64]) -> f64 {
        v.iter().map(|x| x * x).sum::<f64>().sqrt()
    }

    fn rel_residual(l: &CsrMatrix<f64>, a: f64, b: f64, x: &[f64], rhs: &[f64]) -> f64 {
        let ax = apply_ref(l, a, b, x);
        let r: Vec<f64> = ax.iter().zip(rhs).map(|(p, q)| p - q).collect();
        norm(&r) / norm(rhs)
    }

    fn rel_diff(x: &[f64], y: &[f64]) -> f64 {
        let d: Vec<f64> = x.iter().zip(y).map(|(p, q)| p - q).collect();
        norm(&d) / norm(y)
    }

    /// Deterministic pseudo-random rhs with a nonzero mean.
    fn test_rhs(n: usize) -> Vec<f64> {
        let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                0.3 + (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    /// (a, b) for Δt = 0.1 and 100 with S = 10, κ = 2, M = 1.
    const CASES: [(f64, f64); 2] = [(0.1 * 10.0, 0.1 * 2.0), (100.0 * 10.0, 100.0 * 2.0)];

    #[test]
    fn test_lattice_is_a_laplacian() {
        assert_eq!(stencil().len(), 28);
        assert!(stencil().iter().all(|&(_, _, w)| w < 0.0));
        let l = lattice(12, 10, true, true);
        assert_eq!(l.nnz(), 12 * 10 * 29);
        for row in l.row_iter() {
            assert!(row.values().iter().sum::<f64>().abs() < 1e-13);
        }
        assert!(is_symmetric(checked(&l).unwrap()));
        assert!(!is_symmetric(checked(&row_scaled(&l)).unwrap()));
        // Consistency: L x² = −Σ w dx² at an interior node, which should approximate Δx² = 2.
        let lf = lattice(15, 15, false, false);
        let f: Vec<f64> = (0..225).map(|i| ((i % 15) as f64).powi(2)).collect();
        let mut y = vec![0.0; 225];
        csr_rows(checked(&lf).unwrap(), &f, &mut y, false, |_, s| s);
        let centre = 7 + 15 * 7;
        let expect: f64 = -stencil()
            .iter()
            .map(|&(dx, _, w)| w * (dx * dx) as f64)
            .sum::<f64>();
        assert!((y[centre] - expect).abs() < 1e-12);
        eprintln!("L x² at an interior node = {}", y[centre]);
        assert!(
            (y[centre] - 2.0).abs() < 0.1,
            "L x² at centre = {}",
            y[centre]
        );
    }

    fn check_both(l: &CsrMatrix<f64>) {
        let n = l.nrows();
        let rhs = test_rhs(n);
        let mut direct = Direct::new(l).unwrap();
        assert!(direct.symmetric());
        let mut cg = Cg::new(l, 1e-11, 20_000).unwrap();
        for &(a, b) in &CASES {
            direct.prepare(a, b).unwrap();
            let mut xd = vec![0.0; n];
            let sd = direct.solve(&rhs, &mut xd).unwrap();
            assert!(sd.residual < 1e-10, "direct residual {}", sd.residual);
            let rd = rel_residual(l, a, b, &xd, &rhs);
            assert!(rd < 1e-10, "direct residual (reference) {rd}");
            assert!(
                (rd - sd.residual).abs() < 1e-12,
                "reported {} vs reference {rd}",
                sd.residual
            );

            cg.prepare(a, b).unwrap();
            let mut xc = vec![0.0; n];
            let sc = cg.solve(&rhs, &mut xc).unwrap();
            assert!(sc.iterations > 0);
            let rc = rel_residual(l, a, b, &xc, &rhs);
            assert!(
                sc.residual < 1e-10 && rc < 1e-10,
                "cg residual {} / {rc}",
                sc.residual
            );
            let d = rel_diff(&xc, &xd);
            eprintln!("n = {n}, a = {a}: cg {} iterations, residual {:.2e}, direct residual {:.2e}, rel diff {d:.2e}", sc.iterations, sc.residual, sd.residual);
            assert!(d < 1e-8, "direct and CG differ by {d} (a = {a}, b = {b})");

            // Warm start from the solution: converges at once.
            let s2 = cg.solve(&rhs, &mut xc).unwrap();
            assert!(
                s2.iterations <= 1,
                "warm start took {} iterations",
                s2.iterations
            );
        }
    }

    #[test]
    fn test_solves_periodic() {
        check_both(&lattice(32, 32, true, true));
    }

    #[test]
    fn test_solves_free_surface() {
        check_both(&lattice(30, 60, false, false));
    }

    #[test]
    fn test_fourier_mode_exact() {
        let n = 32;
        let l = lattice(n, n, true, true);
        let k = 2.0 * PI * 3.0 / n as f64;
        let lambda: f64 = stencil()
            .iter()
            .map(|&(dx, _, w)| w * (1.0 - (k * dx as f64).cos()))
            .sum();
        assert!(lambda < 0.0);
        let rhs: Vec<f64> = (0..n * n).map(|i| (k * (i % n) as f64).cos()).collect();
        let mut direct = Direct::new(&l).unwrap();
        let mut cg = Cg::new(&l, 1e-11, 20_000).unwrap();
        for &(a, b) in &CASES {
            let exact: Vec<f64> = rhs
                .iter()
                .map(|v| v / (1.0 - a * lambda + b * lambda * lambda))
                .collect();
            direct.prepare(a, b).unwrap();
            let mut x = vec![0.0; n * n];
            direct.solve(&rhs, &mut x).unwrap();
            assert!(
                rel_diff(&x, &exact) < 1e-10,
                "direct vs exact: {}",
                rel_diff(&x, &exact)
            );
            cg.prepare(a, b).unwrap();
            let mut x = vec![0.0; n * n];
            cg.solve(&rhs, &mut x).unwrap();
            assert!(
                rel_diff(&x, &exact) < 1e-10,
                "cg vs exact: {}",
                rel_diff(&x, &exact)
            );
        }
    }

    #[test]
    fn test_cache() {
        let l = lattice(20, 20, true, false);
        let n = l.nrows();
        let rhs = test_rhs(n);
        let mut d = Direct::new(&l).unwrap();
        let (a, b) = CASES[0];
        let (a2, b2) = CASES[1];
        d.prepare(a, b).unwrap();
        let mut x1 = vec![0.0; n];
        d.solve(&rhs, &mut x1).unwrap();
        d.prepare(a2, b2).unwrap();
        let mut x2 = vec![0.0; n];
        d.solve(&rhs, &mut x2).unwrap();
        d.prepare(a, b).unwrap();
        assert_eq!(d.factorisations(), 2);
        let mut x3 = vec![0.0; n];
        d.solve(&rhs, &mut x3).unwrap();
        assert_eq!(x1, x3, "cached factorisation must give the same answer");
        assert!(rel_diff(&x1, &x2) > 1e-3, "the two systems must differ");
        assert!(rel_residual(&l, a, b, &x3, &rhs) < 1e-10);

        // LRU: 7 new (a, b) (k = 0 is (a, b) itself) fill the cache and evict (a2, b2), the least
        // recently used; a ladder of ≤ 8 values never refactorises.
        for k in 0..8 {
            d.prepare(a * (1.0 + k as f64), b * (1.0 + k as f64))
                .unwrap();
        }
        // (a, b) was the first of those (k = 0) and is cached; (a2, b2) has been evicted.
        assert_eq!(d.factorisations(), 2 + 7);
        d.prepare(a, b).unwrap();
        assert_eq!(d.factorisations(), 9);
        d.prepare(a2, b2).unwrap();
        assert_eq!(d.factorisations(), 10);
        let mut x4 = vec![0.0; n];
        d.solve(&rhs, &mut x4).unwrap();
        assert_eq!(x2, x4);
        for _ in 0..3 {
            for k in 0..8 {
                d.prepare(a * 0.5f64.powi(k), b * 0.5f64.powi(k)).unwrap();
            }
        }
        // k = 0 is (a, b), already cached: 7 new ones the first sweep, none afterwards.
        assert_eq!(d.factorisations(), 17);
        // Cache capacity 1: alternating refactorises each time.
        d.set_cache_capacity(1);
        let f0 = d.factorisations();
        d.prepare(a, b).unwrap();
        d.prepare(a2, b2).unwrap();
        d.prepare(a, b).unwrap();
        d.prepare(a, b).unwrap();
        assert_eq!(d.factorisations(), f0 + 3);
        let mut x5 = vec![0.0; n];
        d.solve(&rhs, &mut x5).unwrap();
        assert_eq!(x1, x5);
    }

    #[test]
    fn test_non_symmetric() {
        let l = row_scaled(&lattice(30, 60, false, false));
        let n = l.nrows();
        let rhs = test_rhs(n);
        let e = Cg::new(&l, 1e-10, 100).unwrap_err();
        assert!(
            matches!(&e, SolveError::Unfit(m) if m.contains("direct")),
            "{e:?}"
        );
        let mut d = Direct::new(&l).unwrap();
        assert!(!d.symmetric());
        assert_eq!(d.name(), "sparse-lu");
        for &(a, b) in &CASES {
            d.prepare(a, b).unwrap();
            let mut x = vec![0.0; n];
            let s = d.solve(&rhs, &mut x).unwrap();
            let r = rel_residual(&l, a, b, &x, &rhs);
            assert!(
                s.residual < 1e-10 && r < 1e-10,
                "LU residual {} / {r}",
                s.residual
            );
        }
        assert_eq!(d.factorisations(), 2);
    }

    #[test]
    fn test_errors() {
        let l = lattice(10, 10, true, true);
        let mut d = Direct::new(&l).unwrap();
        let mut cg = Cg::new(&l, 1e-10, 100).unwrap();
        let rhs = vec![1.0; 100];
        let mut x = vec![0.0; 100];
        // Each failure is of its kind, so a caller can tell them apart.
        let misuse = |r: Result<SolveStats, SolveError>| matches!(r, Err(SolveError::Misuse(_)));
        assert!(misuse(d.solve(&rhs, &mut x)));
        assert!(misuse(cg.solve(&rhs, &mut x)));
        d.prepare(1.0, 0.2).unwrap();
        cg.prepare(1.0, 0.2).unwrap();
        assert!(misuse(d.solve(&rhs[..99], &mut x)));
        assert!(misuse(cg.solve(&rhs, &mut x[..99])));
        assert!(matches!(
            d.prepare(f64::NAN, 0.2),
            Err(SolveError::NonFinite(_))
        ));
        // Too few iterations: an error naming the iteration count.
        let mut cg2 = Cg::new(&l, 1e-14, 2).unwrap();
        cg2.prepare(1000.0, 200.0).unwrap();
        let rhs = test_rhs(100);
        let e = cg2.solve(&rhs, &mut vec![0.0; 100]).unwrap_err();
        assert!(
            matches!(&e, SolveError::Inaccurate(m) if m.contains("2 iterations")),
            "{e:?}"
        );
        // Zero rhs.
        let s = cg.solve(&vec![0.0; 100], &mut x).unwrap();
        assert_eq!(s.residual, 0.0);
        assert!(x.iter().all(|&v| v == 0.0));
        assert!(Direct::new(&CsrMatrix::<f64>::zeros(0, 0)).is_err());
    }

    #[test]
    fn test_parallel_matvec_is_deterministic() {
        let l = lattice(150, 300, true, false);
        let n = l.nrows();
        let x = test_rhs(n);
        let (mut y1, mut y2) = (vec![0.0; n], vec![0.0; n]);
        csr_rows(&l, &x, &mut y1, false, |_, s| s);
        csr_rows(&l, &x, &mut y2, true, |_, s| s);
        assert_eq!(y1, y2);
        let mut p = vec![0.0; n.div_ceil(DOT_CHUNK)];
        assert_eq!(
            dot(&x, &y1, &mut p, false).to_bits(),
            dot(&x, &y1, &mut p, true).to_bits()
        );
    }

    #[test]
    fn test_forced_lu_matches_cholesky() {
        let l = lattice(30, 60, false, false);
        let n = l.nrows();
        let rhs = test_rhs(n);
        let mut c = Direct::new(&l).unwrap();
        let mut u = Direct::new_lu(&l).unwrap();
        assert!(c.symmetric() && !u.symmetric());
        for &(a, b) in &CASES {
            c.prepare(a, b).unwrap();
            u.prepare(a, b).unwrap();
            let (mut xc, mut xu) = (vec![0.0; n], vec![0.0; n]);
            c.solve(&rhs, &mut xc).unwrap();
            let s = u.solve(&rhs, &mut xu).unwrap();
            assert!(s.residual < 1e-10 && rel_residual(&l, a, b, &xu, &rhs) < 1e-10);
            assert!(
                rel_diff(&xu, &xc) < 1e-12,
                "LU vs Cholesky {}",
                rel_diff(&xu, &xc)
            );
        }
    }

    fn mixed_150x300() -> CsrMatrix<f64> {
        lattice(150, 300, true, false)
    }

    /// faer's parallel numeric Cholesky on the 150×300 case must match the sequential one:
    /// `cargo test --release -- --ignored --nocapture parallel`
    #[test]
    #[ignore]
    fn parallel_cholesky_150x300() {
        let l = mixed_150x300();
        let n = l.nrows();
        let rhs = test_rhs(n);
        let mut seq = Direct::new(&l).unwrap();
        let mut par = Direct::new(&l).unwrap();
        par.set_parallelism(Par::rayon(0)).unwrap();
        eprintln!("rayon threads: {}", rayon::current_num_threads());
        for &(a, b) in &CASES {
            let (mut xs, mut xp) = (vec![0.0; n], vec![0.0; n]);
            let t = Instant::now();
            seq.prepare(a, b).unwrap();
            let t_seq = t.elapsed();
            seq.solve(&rhs, &mut xs).unwrap();
            let t = Instant::now();
            par.prepare(a, b).unwrap();
            let t_par = t.elapsed();
            let s = par.solve(&rhs, &mut xp).unwrap();
            let r = rel_residual(&l, a, b, &xp, &rhs);
            let d = rel_diff(&xp, &xs);
            eprintln!(
                "a = {a}: numeric Seq {t_seq:.3?}, Par::rayon {t_par:.3?}; rayon residual {:.2e} (reference {r:.2e}), rel diff vs Seq {d:.2e}",
                s.residual
            );
            assert!(s.residual < 1e-10 && r < 1e-10);
            assert!(d < 1e-12);
        }
    }

    /// Timings: `cargo test --release -- --ignored --nocapture timings`
    #[test]
    #[ignore]
    fn timings() {
        for (label, l) in [
            ("100x100 periodic", lattice(100, 100, true, true)),
            ("150x300 periodic-x free-y", mixed_150x300()),
            ("150x300 row-scaled (LU)", row_scaled(&mixed_150x300())),
        ] {
            let n = l.nrows();
            let rhs = test_rhs(n);
            let t = Instant::now();
            let mut d = Direct::new(&l).unwrap();
            let t_new = t.elapsed();
            let t = Instant::now();
            if d.symmetric() {
                factorize_symbolic_cholesky(
                    d.pattern.as_ref(),
                    Side::Lower,
                    SymmetricOrdering::Amd,
                    CholeskySymbolicParams::default(),
                )
                .unwrap();
            } else {
                factorize_symbolic_lu(d.pattern.as_ref(), LuSymbolicParams::default()).unwrap();
            }
            let t_sym = t.elapsed();
            eprintln!(
                "{label}: n = {n}, nnz(L) = {}, nnz(A) = {}, Cholesky factor values = {:?}\n  \
                 new {t_new:.3?} (of which symbolic {t_sym:.3?})",
                l.nnz(),
                d.nnz(),
                d.factor_len(),
            );
            for &(a, b) in &CASES {
                let t = Instant::now();
                d.prepare(a, b).unwrap();
                let t_num = t.elapsed();
                let mut x = vec![0.0; n];
                let t = Instant::now();
                let s = d.solve(&rhs, &mut x).unwrap();
                let t_solve = t.elapsed();
                eprintln!(
                    "  {} a = {a}, b = {b}: numeric {t_num:.3?}, solve+check {t_solve:.3?}, residual {:.2e}",
                    d.name(),
                    s.residual
                );
            }
            if !d.symmetric() {
                continue;
            }
            for dt in [0.1, 10.0, 100.0] {
                let (a, b) = (10.0 * dt, 2.0 * dt);
                let mut cg = Cg::new(&l, 1e-10, 100_000).unwrap();
                cg.prepare(a, b).unwrap();
                let mut x = vec![0.0; n];
                let t = Instant::now();
                let s = cg.solve(&rhs, &mut x).unwrap();
                eprintln!(
                    "  cg Δt = {dt}: {} iterations, {:.3?}, residual {:.2e}",
                    s.iterations,
                    t.elapsed(),
                    s.residual
                );
            }
        }
    }
}
