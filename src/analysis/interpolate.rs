//! Particle fields interpolated onto an image grid, for scenes whose particles are not a lattice:
//! ParaView's Contour, Slice and Clip need a grid, and particles off a lattice have none.
//!
//! At a grid node x the value is the Shepard-normalised SPH sum
//! Σ_j V_j f_j W(x − x_j) / Σ_j V_j W(x − x_j), which reproduces a constant exactly and does not
//! darken a free surface (the bare sum falls to about half there). A node with no particle within
//! the kernel's support takes the value of its nearest particle instead, so no node is ever NaN.
//! The denominator is returned as `coverage` (about 1 in the bulk, since W integrates to 1, about
//! ½ on a flat free surface, 0 beyond the support) and thresholded at ½ as `inside`: a Clip or
//! Threshold on it keeps the body, and a Contour of a field at an interface level within it is
//! the interface; outside, the nearest-particle values only keep the contour finite.

use rayon::prelude::*;

use crate::io::ImageGrid;
use crate::kernel::Kernel;

/// What [`shepard_image`] returns, each array in the grid's point order.
#[derive(Clone, Debug, PartialEq)]
pub struct ShepardImage {
    /// One array a field, in the order of the fields given.
    pub fields: Vec<Vec<f64>>,
    /// Σ_j V_j W(x − x_j).
    pub coverage: Vec<f64>,
    /// 1 where `coverage` ≥ ½ (half its bulk value), else 0.
    pub inside: Vec<f64>,
}

/// The coverage at and above which a node is inside the body.
pub const INSIDE_COVERAGE: f64 = 0.5;

/// Interpolate the particle fields `values` (each one value a particle) onto the nodes of `grid`
/// (see the module doc for the rule). The space has `box_lengths.len()` axes (1 to 3; the grid's
/// and the particles' further coordinates are ignored), of which the periodic ones wrap at their
/// box length by minimum image; a free axis needs no length (its entry is not read).
///
/// # Panics
///
/// On inputs that are a caller's error: no particles, a count of volumes or values other than
/// the particles', a position or value that is not finite, a volume that is not positive, a
/// periodic axis shorter than twice the kernel's support (a particle would meet a node through
/// two images), or `periodic` not of the axes' length.
pub fn shepard_image(
    points: &[[f64; 3]],
    volumes: &[f64],
    values: &[&[f64]],
    grid: &ImageGrid,
    box_lengths: &[f64],
    periodic: &[bool],
    kernel: &dyn Kernel,
) -> ShepardImage {
    let dim = box_lengths.len();
    let radius = kernel.support_radius();
    assert!((1..=3).contains(&dim), "{dim} axes: 1 to 3");
    assert_eq!(periodic.len(), dim, "one periodic flag an axis");
    assert!(!points.is_empty(), "no particles to interpolate from");
    assert_eq!(volumes.len(), points.len(), "one volume a particle");
    assert!(
        points
            .iter()
            .all(|p| p[..dim].iter().all(|x| x.is_finite())),
        "a particle position is not finite"
    );
    assert!(
        volumes.iter().all(|&v| v > 0.0 && v.is_finite()),
        "a particle volume is not positive and finite"
    );
    for (k, f) in values.iter().enumerate() {
        assert_eq!(f.len(), points.len(), "field {k}: one value a particle");
        assert!(
            f.iter().all(|v| v.is_finite()),
            "field {k}: a value is not finite"
        );
    }
    assert!(
        grid.origin
            .iter()
            .chain(&grid.spacing)
            .all(|x| x.is_finite()),
        "the grid's origin or spacing is not finite"
    );
    for a in (0..dim).filter(|&a| periodic[a]) {
        assert!(
            box_lengths[a] >= 2.0 * radius,
            "periodic axis {a} of length {} is shorter than twice the support {radius}",
            box_lengths[a]
        );
    }
    let space = Space::new(box_lengths, periodic);
    let cells = Cells::new(&space, points, radius);

    // Node-major: the coverage, then each field's sum (its value once normalised).
    let width = values.len() + 1;
    let mut sums = vec![0.0; grid.len() * width];
    sums.par_chunks_mut(width)
        .enumerate()
        .for_each(|(node, out)| {
            let x = grid.position(node);
            cells.for_each_near(&space, &x, |j, d| {
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if r2 < radius * radius {
                    let w = volumes[j] * kernel.w(r2.sqrt());
                    out[0] += w;
                    for (o, f) in out[1..].iter_mut().zip(values) {
                        *o += w * f[j];
                    }
                }
            });
            if out[0] > 0.0 {
                let den = out[0];
                out[1..].iter_mut().for_each(|o| *o /= den);
            }
        });
    let uncovered: Vec<usize> = (0..grid.len())
        .filter(|&node| !(sums[node * width] > 0.0))
        .collect();
    if !uncovered.is_empty() {
        let tree = KdTree::new(&space, points);
        let nearest: Vec<usize> = uncovered
            .par_iter()
            .map(|&node| tree.nearest(&space, &grid.position(node)))
            .collect();
        for (&node, &j) in uncovered.iter().zip(&nearest) {
            for (o, f) in sums[node * width + 1..][..values.len()]
                .iter_mut()
                .zip(values)
            {
                *o = f[j];
            }
        }
    }

    let coverage: Vec<f64> = sums.iter().step_by(width).copied().collect();
    let inside = coverage
        .iter()
        .map(|&c| if c >= INSIDE_COVERAGE { 1.0 } else { 0.0 })
        .collect();
    let fields = (1..width)
        .map(|k| sums.iter().skip(k).step_by(width).copied().collect())
        .collect();
    ShepardImage {
        fields,
        coverage,
        inside,
    }
}

/// The axes of the space and how they wrap.
struct Space {
    dim: usize,
    periodic: [bool; 3],
    length: [f64; 3],
}

impl Space {
    fn new(box_lengths: &[f64], periodic: &[bool]) -> Space {
        let mut space = Space {
            dim: box_lengths.len(),
            periodic: [false; 3],
            length: [0.0; 3],
        };
        for a in (0..space.dim).filter(|&a| periodic[a]) {
            space.periodic[a] = true;
            space.length[a] = box_lengths[a];
        }
        space
    }

    /// `x` with its periodic coordinates brought into `[0, L)`.
    fn wrap(&self, x: &[f64; 3]) -> [f64; 3] {
        let mut y = [0.0; 3];
        for a in 0..self.dim {
            y[a] = if self.periodic[a] {
                let l = self.length[a];
                // rem_euclid can round up to l itself.
                let v = x[a].rem_euclid(l);
                if v < l {
                    v
                } else {
                    0.0
                }
            } else {
                x[a]
            };
        }
        y
    }

    /// `x − y`, by minimum image on the periodic axes, 0 on the axes the space lacks.
    fn displacement(&self, x: &[f64; 3], y: &[f64; 3]) -> [f64; 3] {
        let mut d = [0.0; 3];
        for a in 0..self.dim {
            let mut v = x[a] - y[a];
            if self.periodic[a] {
                let l = self.length[a];
                v -= l * (v / l).round();
            }
            d[a] = v;
        }
        d
    }
}

/// The particles sorted into cells at least the support wide: a node meets only the particles
/// of its own and the adjacent cells. A free axis spans the particles' extent (a node beyond it
/// is placed in the edge cell), a periodic one its box.
struct Cells {
    lower: [f64; 3],
    size: [f64; 3],
    counts: [usize; 3],
    start: Vec<usize>,
    order: Vec<usize>,
    wrapped: Vec<[f64; 3]>,
}

impl Cells {
    fn new(space: &Space, points: &[[f64; 3]], radius: f64) -> Cells {
        let wrapped: Vec<[f64; 3]> = points.iter().map(|p| space.wrap(p)).collect();
        let mut cells = Cells {
            lower: [0.0; 3],
            size: [1.0; 3],
            counts: [1; 3],
            start: Vec::new(),
            order: Vec::new(),
            wrapped: Vec::new(),
        };
        let mut extents = [0.0; 3];
        for (a, extent) in extents.iter_mut().enumerate().take(space.dim) {
            *extent = if space.periodic[a] {
                space.length[a]
            } else {
                let (lo, hi) = wrapped
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |m, p| {
                        (m.0.min(p[a]), m.1.max(p[a]))
                    });
                cells.lower[a] = lo;
                hi - lo
            };
            cells.counts[a] = ((*extent / radius).floor() as usize).clamp(1, 1 << 20);
        }
        // Sparse particles on a wide free axis: fewer, larger cells rather than mostly empty ones.
        let limit = (8 * points.len()).max(1 << 12) as f64;
        let total = cells.counts.iter().map(|&n| n as f64).product::<f64>();
        if total > limit {
            let shrink = (total / limit).powf(1.0 / space.dim as f64);
            for n in &mut cells.counts[..space.dim] {
                *n = ((*n as f64 / shrink).floor() as usize).max(1);
            }
        }
        let axes = cells.size.iter_mut().zip(&extents).zip(&cells.counts);
        for ((size, &extent), &n) in axes.take(space.dim) {
            *size = if extent > 0.0 {
                extent / n as f64
            } else {
                radius
            };
        }
        let total = cells.counts.iter().product::<usize>();
        let of: Vec<usize> = wrapped.iter().map(|p| cells.flat(cells.cell(p))).collect();
        let mut start = vec![0usize; total + 1];
        for &c in &of {
            start[c + 1] += 1;
        }
        for c in 0..total {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0usize; points.len()];
        for (j, &c) in of.iter().enumerate() {
            order[fill[c]] = j;
            fill[c] += 1;
        }
        cells.start = start;
        cells.order = order;
        cells.wrapped = wrapped;
        cells
    }

    /// The cell of the (wrapped) position `x`, clamped into the grid of cells.
    fn cell(&self, x: &[f64; 3]) -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..3 {
            let i = ((x[a] - self.lower[a]) / self.size[a]).floor();
            c[a] = i.clamp(0.0, (self.counts[a] - 1) as f64) as usize;
        }
        c
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        c[0] + self.counts[0] * (c[1] + self.counts[1] * c[2])
    }

    /// `visit(j, x − x_j)` for every particle `j` of the cells around `x`'s, each once.
    fn for_each_near(&self, space: &Space, x: &[f64; 3], mut visit: impl FnMut(usize, [f64; 3])) {
        let x = space.wrap(x);
        let home = self.cell(&x);
        // The cells within one of `home` along axis `a`, each once (an axis may have fewer than 3).
        let around = |a: usize| -> ([usize; 3], usize) {
            let n = self.counts[a] as isize;
            let mut v = [0usize; 3];
            let mut len = 0;
            for d in -1..=1 {
                let c = home[a] as isize + d;
                let c = if space.periodic[a] {
                    c.rem_euclid(n)
                } else if (0..n).contains(&c) {
                    c
                } else {
                    continue;
                } as usize;
                if !v[..len].contains(&c) {
                    v[len] = c;
                    len += 1;
                }
            }
            (v, len)
        };
        let ((r0, n0), (r1, n1), (r2, n2)) = (around(0), around(1), around(2));
        for &k in &r2[..n2] {
            for &j in &r1[..n1] {
                for &i in &r0[..n0] {
                    let c = self.flat([i, j, k]);
                    for &p in &self.order[self.start[c]..self.start[c + 1]] {
                        visit(p, space.displacement(&x, &self.wrapped[p]));
                    }
                }
            }
        }
    }
}

/// A k-d tree over the particles, for the nearest particle of a node beyond every support (a
/// cell search would have to walk every empty cell between).
struct KdTree {
    dim: usize,
    /// Particle indices, each range's median at its middle.
    order: Vec<usize>,
    wrapped: Vec<[f64; 3]>,
}

impl KdTree {
    fn new(space: &Space, points: &[[f64; 3]]) -> KdTree {
        let mut tree = KdTree {
            dim: space.dim,
            order: (0..points.len()).collect(),
            wrapped: points.iter().map(|p| space.wrap(p)).collect(),
        };
        tree.build(0, points.len(), 0);
        tree
    }

    fn build(&mut self, lo: usize, hi: usize, depth: usize) {
        if hi - lo <= 1 {
            return;
        }
        let axis = depth % self.dim;
        let mid = (lo + hi) / 2;
        let wrapped = &self.wrapped;
        self.order[lo..hi].select_nth_unstable_by(mid - lo, |&i, &j| {
            wrapped[i][axis]
                .total_cmp(&wrapped[j][axis])
                .then(i.cmp(&j))
        });
        self.build(lo, mid, depth + 1);
        self.build(mid + 1, hi, depth + 1);
    }

    /// The particle nearest to `x` by minimum image (the lowest index of those equally near): the
    /// nearest to any of `x`'s images one box away on the periodic axes, the particles being in
    /// the box.
    fn nearest(&self, space: &Space, x: &[f64; 3]) -> usize {
        let x = space.wrap(x);
        let mut best = (f64::INFINITY, usize::MAX);
        let shifts = |a: usize| -> Vec<f64> {
            if a < space.dim && space.periodic[a] {
                vec![0.0, -space.length[a], space.length[a]]
            } else {
                vec![0.0]
            }
        };
        for &s2 in &shifts(2) {
            for &s1 in &shifts(1) {
                for &s0 in &shifts(0) {
                    let q = [x[0] + s0, x[1] + s1, x[2] + s2];
                    self.search(&q, 0, self.order.len(), 0, &mut best);
                }
            }
        }
        best.1
    }

    fn search(&self, q: &[f64; 3], lo: usize, hi: usize, depth: usize, best: &mut (f64, usize)) {
        if lo >= hi {
            return;
        }
        let mid = (lo + hi) / 2;
        let j = self.order[mid];
        let p = &self.wrapped[j];
        let d2: f64 = (0..self.dim).map(|a| (q[a] - p[a]).powi(2)).sum();
        if d2 < best.0 || (d2 == best.0 && j < best.1) {
            *best = (d2, j);
        }
        let axis = depth % self.dim;
        let gap = q[axis] - p[axis];
        let (near, far) = if gap < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(q, near.0, near.1, depth + 1, best);
        if gap * gap <= best.0 {
            self.search(q, far.0, far.1, depth + 1, best);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::QuinticSpline;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// An `nx × ny` lattice of spacing 1 (particle `(i, j)` at `(i + ½, j + ½)`), each particle
    /// moved by up to `jitter` spacings along each axis.
    fn particles(nx: usize, ny: usize, jitter: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..nx * ny)
            .map(|k| {
                let mut dx = || jitter * (2.0 * rng.gen::<f64>() - 1.0);
                [
                    (k % nx) as f64 + 0.5 + dx(),
                    (k / nx) as f64 + 0.5 + dx(),
                    0.0,
                ]
            })
            .collect()
    }

    /// The kernel of the scenes: support 3.1 spacings.
    fn kernel() -> QuinticSpline {
        QuinticSpline::with_support(3.1, 2)
    }

    /// The sum of the module doc by brute force over every particle, and the nearest particle.
    fn brute_force(
        points: &[[f64; 3]],
        volumes: &[f64],
        f: &[f64],
        x: &[f64; 3],
        space: &Space,
        kernel: &dyn Kernel,
    ) -> (f64, f64, usize) {
        let (mut den, mut num, mut nearest) = (0.0, 0.0, (f64::INFINITY, 0));
        for (j, p) in points.iter().enumerate() {
            let d = space.displacement(x, p);
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if r < kernel.support_radius() {
                den += volumes[j] * kernel.w(r);
                num += volumes[j] * kernel.w(r) * f[j];
            }
            if r < nearest.0 {
                nearest = (r, j);
            }
        }
        (den, num / den, nearest.1)
    }

    /// A grid reaching past the particles on every side, periodic along x: the constant comes
    /// back to rounding everywhere, the nodes beyond every support included (they take the
    /// nearest particle's value), and nothing is NaN.
    #[test]
    fn a_constant_is_reproduced_on_every_node() {
        let points = particles(16, 10, 0.2, 1);
        let volumes = vec![1.0; points.len()];
        let (a, b) = (vec![0.37; points.len()], vec![-2.5e3; points.len()]);
        let grid = ImageGrid {
            counts: [33, 53, 1],
            origin: [0.0, -8.0, 0.0],
            spacing: [0.5; 3],
        };
        let image = shepard_image(
            &points,
            &volumes,
            &[&a, &b],
            &grid,
            &[16.0, 10.0],
            &[true, false],
            &kernel(),
        );
        let uncovered = image.coverage.iter().filter(|&&c| c == 0.0).count();
        assert!(uncovered > 100, "{uncovered} nodes beyond the support");
        for (field, want) in image.fields.iter().zip([0.37, -2.5e3]) {
            for (k, v) in field.iter().enumerate() {
                assert!(
                    (v - want).abs() <= 4.0 * f64::EPSILON * want.abs(),
                    "node {k}: {v}"
                );
            }
        }
        assert!(image.coverage.iter().all(|c| c.is_finite() && *c >= 0.0));
        // Inside: the bulk (about 1), not the void; a free surface is about half covered.
        let at = |x: f64, y: f64| {
            let i = (x / 0.5).round() as usize;
            let j = ((y + 8.0) / 0.5).round() as usize;
            i + 33 * j
        };
        let bulk = image.coverage[at(8.0, 4.8)];
        assert!((bulk - 1.0).abs() < 0.05, "{bulk}");
        assert_eq!(image.inside[at(8.0, 4.8)], 1.0);
        assert_eq!(image.inside[at(8.0, -5.0)], 0.0);
        assert!(image.inside.iter().all(|&v| v == 0.0 || v == 1.0));
        let edge = image.coverage[at(8.0, 0.0)];
        assert!((edge - 0.5).abs() < 0.1, "{edge}");
    }

    /// The worst and the root-mean-square error, in spacings of the gradient, of a linear field
    /// on the nodes one support inside a 40 × 40 set perturbed by `jitter`.
    fn linear_error(jitter: f64, seed: u64) -> (f64, f64) {
        let points = particles(40, 40, jitter, seed);
        let volumes = vec![1.0; points.len()];
        let grad = [0.3, -0.7];
        let f: Vec<f64> = points
            .iter()
            .map(|p| 1.5 + grad[0] * p[0] + grad[1] * p[1])
            .collect();
        let grid = ImageGrid {
            counts: [101, 101, 1],
            origin: [0.0; 3],
            spacing: [0.4, 0.4, 1.0],
        };
        let k = kernel();
        let image = shepard_image(
            &points,
            &volumes,
            &[&f],
            &grid,
            &[40.0, 40.0],
            &[false, false],
            &k,
        );
        let norm = (grad[0] * grad[0] + grad[1] * grad[1]).sqrt();
        let margin = 0.5 + jitter + k.support_radius();
        let (mut worst, mut squares, mut nodes) = (0.0f64, 0.0, 0);
        for (node, v) in image.fields[0].iter().enumerate() {
            let x = grid.position(node);
            if x[..2].iter().all(|&c| c >= margin && c <= 40.0 - margin) {
                let e = (v - (1.5 + grad[0] * x[0] + grad[1] * x[1])).abs() / norm;
                worst = worst.max(e);
                squares += e * e;
                nodes += 1;
            }
        }
        assert!(nodes > 5000, "{nodes}");
        (worst, (squares / nodes as f64).sqrt())
    }

    /// Shepard's rule is exact for constants only: for a linear field the error is the gradient
    /// times the weights' centroid offset from the node. Measured with the scenes' kernel on six
    /// sets perturbed by up to 20 % of the spacing on each axis: at worst 0.14 to 0.18 spacings of
    /// the gradient, 0.042 to 0.046 root mean square; half as much at 10 %, and 7e-5 at worst on
    /// the regular lattice.
    #[test]
    fn a_linear_field_is_close_in_the_interior_of_a_perturbed_set() {
        let (worst, rms) = linear_error(0.2, 0);
        assert!(worst < 0.25 && rms < 0.06, "{worst} {rms} spacings");
        assert!(rms > 0.02, "{rms}: the rule is not exact for linear fields");
        let (worst, _) = linear_error(0.0, 0);
        assert!(worst < 2e-4, "{worst} spacings on the regular lattice");
    }

    /// On a periodic lattice whose grid is the particles, a plane wave comes back damped by the
    /// kernel's discrete smoothing factor S(k) = Σ_j W_j cos(k·(x − x_j)) / Σ_j W_j, and only by it.
    #[test]
    fn on_the_lattice_the_error_is_the_kernels_smoothing() {
        let (nx, ny) = (32, 24);
        let points = particles(nx, ny, 0.0, 0);
        let volumes = vec![1.0; points.len()];
        let wave = [
            2.0 * std::f64::consts::PI * 2.0 / 32.0,
            2.0 * std::f64::consts::PI / 24.0,
        ];
        let f: Vec<f64> = points
            .iter()
            .map(|p| (wave[0] * p[0] + wave[1] * p[1] + 0.3).sin())
            .collect();
        let grid = ImageGrid::lattice(&[nx, ny], 1.0);
        let k = kernel();
        let image = shepard_image(
            &points,
            &volumes,
            &[&f],
            &grid,
            &[32.0, 24.0],
            &[true, true],
            &k,
        );
        let (mut num, mut den) = (0.0, 0.0);
        for di in -3i32..=3 {
            for dj in -3i32..=3 {
                let r = ((di * di + dj * dj) as f64).sqrt();
                if r < k.support_radius() {
                    den += k.w(r);
                    num += k.w(r) * (wave[0] * di as f64 + wave[1] * dj as f64).cos();
                }
            }
        }
        let s = num / den;
        assert!(s < 1.0 && s > 0.9, "{s}");
        for (node, v) in image.fields[0].iter().enumerate() {
            assert!(
                (v - s * f[node]).abs() < 1e-12,
                "node {node}: {v} {}",
                f[node]
            );
            assert!((v - f[node]).abs() <= (1.0 - s) + 1e-12);
        }
        assert!(image.inside.iter().all(|&v| v == 1.0));
    }

    /// A node just past x = 0 meets the particles just below x = L across the periodic axis, and
    /// the nearest particle of a node beyond every support is found through the wrap too.
    #[test]
    fn periodic_axes_wrap() {
        let (nx, ny) = (20, 8);
        let points = particles(nx, ny, 0.2, 3);
        let volumes = vec![1.0; points.len()];
        let right: Vec<f64> = points
            .iter()
            .map(|p| if p[0] > 17.0 { 1.0 } else { 0.0 })
            .collect();
        let grid = ImageGrid {
            counts: [1, 3, 1],
            origin: [0.05, 3.0, 0.0],
            spacing: [1.0, 0.5, 1.0],
        };
        let k = kernel();
        let run = |periodic: [bool; 2]| {
            shepard_image(
                &points,
                &volumes,
                &[&right],
                &grid,
                &[20.0, 8.0],
                &periodic,
                &k,
            )
        };
        let wrapped = run([true, false]);
        let open = run([false, false]);
        for node in 0..3 {
            assert!(wrapped.fields[0][node] > 0.2, "{:?}", wrapped.fields);
            assert_eq!(open.fields[0][node], 0.0);
            assert!(wrapped.coverage[node] > 0.9 && open.coverage[node] < 0.7);
        }
        // The nearest particle of a node 0.05 beyond x = 0 and far below the set is one just below
        // x = L when that is nearer through the wrap.
        let mut points = points.clone();
        points.push([19.9, -5.0, 0.0]);
        let volumes = vec![1.0; points.len()];
        let marked: Vec<f64> = (0..points.len())
            .map(|j| if j == points.len() - 1 { 7.0 } else { 0.0 })
            .collect();
        let grid = ImageGrid {
            counts: [1, 1, 1],
            origin: [0.05, -9.0, 0.0],
            spacing: [1.0; 3],
        };
        let far = |periodic: [bool; 2]| {
            shepard_image(
                &points,
                &volumes,
                &[&marked],
                &grid,
                &[20.0, 8.0],
                &periodic,
                &k,
            )
        };
        assert_eq!(far([true, false]).fields[0], [7.0]);
        assert_eq!(far([true, false]).coverage, [0.0]);
        assert_eq!(far([false, false]).fields[0], [0.0]);
    }

    /// Covered and uncovered nodes of `shepard_image` against [`brute_force`].
    fn agrees_with_brute_force(
        points: &[[f64; 3]],
        volumes: &[f64],
        f: &[f64],
        grid: &ImageGrid,
        lengths: &[f64],
        periodic: &[bool],
        k: &dyn Kernel,
    ) -> (usize, usize) {
        let image = shepard_image(points, volumes, &[f], grid, lengths, periodic, k);
        let space = Space::new(lengths, periodic);
        let (mut covered, mut uncovered) = (0, 0);
        for node in 0..grid.len() {
            let x = grid.position(node);
            let (den, value, nearest) = brute_force(points, volumes, f, &x, &space, k);
            assert!((image.coverage[node] - den).abs() < 1e-13, "node {node}");
            if den > 0.0 {
                assert!((image.fields[0][node] - value).abs() < 1e-12, "node {node}");
                covered += 1;
            } else {
                assert_eq!(image.fields[0][node], f[nearest], "node {node}");
                uncovered += 1;
            }
        }
        (covered, uncovered)
    }

    /// The cell list and the k-d tree against every particle, in 3D with a mix of periodic and
    /// free axes and a grid reaching past the particles; and in 1D with two clusters far apart
    /// (the cells then wider than the support).
    #[test]
    fn cells_and_tree_agree_with_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let lengths = [9.0, 7.5, 8.0];
        let points: Vec<[f64; 3]> = (0..300)
            .map(|_| [0, 1, 2].map(|a| rng.gen::<f64>() * lengths[a]))
            .collect();
        let f: Vec<f64> = (0..300).map(|_| rng.gen::<f64>() - 0.5).collect();
        let volumes: Vec<f64> = (0..300).map(|_| 0.5 + rng.gen::<f64>()).collect();
        let grid = ImageGrid {
            counts: [10, 14, 9],
            origin: [-0.3, -4.0, 0.1],
            spacing: [1.0, 1.2, 0.9],
        };
        let k = QuinticSpline::with_support(3.0, 3);
        let periodic = [true, false, true];
        let (covered, uncovered) =
            agrees_with_brute_force(&points, &volumes, &f, &grid, &lengths, &periodic, &k);
        assert!(covered > 100 && uncovered > 100, "{covered} {uncovered}");

        let points: Vec<[f64; 3]> = (0..40)
            .map(|j| [j as f64 * 0.5 + if j < 20 { 0.0 } else { 1e7 }, 0.0, 0.0])
            .collect();
        let f: Vec<f64> = (0..40).map(|j| (j as f64).sin()).collect();
        let grid = ImageGrid {
            counts: [200, 1, 1],
            origin: [-2.0, 0.0, 0.0],
            spacing: [0.1, 1.0, 1.0],
        };
        let k = QuinticSpline::with_support(1.6, 1);
        let cells = Cells::new(&Space::new(&[0.0], &[false]), &points, 1.6);
        assert!(cells.counts[0] <= 1 << 12, "{:?}", cells.counts);
        let (covered, uncovered) =
            agrees_with_brute_force(&points, &[0.5; 40], &f, &grid, &[0.0], &[false], &k);
        assert!(covered > 100 && uncovered > 10, "{covered} {uncovered}");
        let far = ImageGrid {
            origin: [1e7 + 5.0, 0.0, 0.0],
            ..grid
        };
        let (covered, uncovered) =
            agrees_with_brute_force(&points, &[0.5; 40], &f, &far, &[0.0], &[false], &k);
        assert!(covered > 100 && uncovered > 10, "{covered} {uncovered}");
    }
}
