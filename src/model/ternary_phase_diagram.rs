//! The phase diagram of the ternary Flory–Huggins model: the spinodal (det H = 0), tie-lines by
//! the common tangent plane, and the binodal traced tie-line by tie-line to its critical point.
//!
//! Two phases α, β coexist when the exchange potentials and the grand potential ω = f − μ·φ are
//! equal in both: μ_P(α) = μ_P(β), μ_N(α) = μ_N(β), ω(α) = ω(β) — the tangent plane of f at α
//! touches f again at β and lies below it everywhere (the lower convex envelope of f is ruled by
//! these tie-lines). The unknowns are the two ends in log-ratio coordinates
//! y = (ln φ_P/φ_S, ln φ_N/φ_S), so that no iterate leaves the simplex and a fraction of 1e-12
//! keeps its precision; Newton's matrix uses H·∂φ/∂y, which has no 1/φ singularities.
//!
//! * The tie-line through a composition φ0: along every line through φ0 (180 directions,
//!   including those parallel to the edges), the lower convex hull of f sampled finely; where φ0
//!   lies under a bridge of that hull, the hull's value at φ0 is an upper bound of the 2D envelope
//!   there, exact along the tie-line. The direction of the least value gives the start; Newton on
//!   the three conditions and "the line through α and β passes through φ0" refines it; the result
//!   is accepted only if its tangent plane lies below f on a fine grid over the simplex.
//! * The binodal: pseudo-arclength continuation of the three conditions from a tie-line through
//!   an unstable composition, both ways, until the tie-line shrinks to a point (a critical point:
//!   stop), lies on an edge (a binary subsystem), stops being the lower envelope (a three-phase
//!   region begins) or runs to a vertex. Seeds are the unstable points of a 60-division grid, most
//!   unstable first, each unless a traced family already sweeps over it (or it lies near a seed
//!   that found no two-phase tie-line, as inside a three-phase triangle).
//! * The spinodal: zeros of φ_P φ_S φ_N det H (a cubic polynomial, see
//!   [`FloryHugginsTernary::spinodal_polynomial_at`]) along lines parallel to the three edges,
//!   found by sign changes and bisection to round-off.

use super::flory_huggins_ternary::{symmetric_eigenvalues, Composition, FloryHugginsTernary};

/// The local stability of a homogeneous composition: the eigenvalues of the Hessian of f.
#[derive(Clone, Copy, Debug)]
pub struct Stability {
    /// Ascending.
    pub eigenvalues: [f64; 2],
    pub det: f64,
}

impl Stability {
    /// Inside the spinodal: H has a negative eigenvalue, so small fluctuations grow.
    pub fn unstable(&self) -> bool {
        self.eigenvalues[0] < 0.0
    }
}

/// The eigenvalues of H(φ) and det H.
pub fn stability(fe: &FloryHugginsTernary, phi: [f64; 2]) -> Stability {
    let c = Composition::from_pn(phi);
    Stability {
        eigenvalues: symmetric_eigenvalues(fe.hessian_at(&c)),
        det: fe.hessian_det_at(&c),
    }
}

/// Two coexisting compositions.
#[derive(Clone, Copy, Debug)]
pub struct TieLine {
    pub alpha: Composition,
    pub beta: Composition,
}

impl TieLine {
    /// |α − β| in (φ_P, φ_N).
    pub fn length(&self) -> f64 {
        (self.alpha.p - self.beta.p).hypot(self.alpha.n - self.beta.n)
    }

    /// The lever rule for an overall composition φ0 on the tie-line: the fractions (of the
    /// volume) in α and in β, w_α α + w_β β = φ0.
    pub fn lever(&self, phi0: [f64; 2]) -> [f64; 2] {
        let d = [self.beta.p - self.alpha.p, self.beta.n - self.alpha.n];
        let r = [phi0[0] - self.alpha.p, phi0[1] - self.alpha.n];
        let w_beta = (r[0] * d[0] + r[1] * d[1]) / (d[0] * d[0] + d[1] * d[1]);
        [1.0 - w_beta, w_beta]
    }

    /// The equilibrium conditions' residuals: μ_P(α) − μ_P(β), μ_N(α) − μ_N(β), ω(α) − ω(β).
    pub fn residual(&self, fe: &FloryHugginsTernary) -> [f64; 3] {
        let (ma, mb) = (fe.mu_at(&self.alpha), fe.mu_at(&self.beta));
        [
            ma[0] - mb[0],
            ma[1] - mb[1],
            fe.grand_potential_at(&self.alpha) - fe.grand_potential_at(&self.beta),
        ]
    }

    /// The least f − (tangent plane at α) away from α and β: ≥ 0 (to round-off) when the
    /// tie-line is the lower envelope, negative when a lower state exists (a third phase, or the
    /// tie-line is metastable). The least value on a grid of 240 divisions per side, more than
    /// 0.02 from both ends, refined by Newton to the stationary point of f − plane near it.
    pub fn envelope_gap(&self, fe: &FloryHugginsTernary) -> f64 {
        self.envelope_gap_on(fe, 240)
    }

    /// [`TieLine::envelope_gap`] on a grid of `k` divisions per side.
    fn envelope_gap_on(&self, fe: &FloryHugginsTernary, k: usize) -> f64 {
        let mu = fe.mu_at(&self.alpha);
        let omega = fe.grand_potential_at(&self.alpha);
        let gap = |c: &Composition| fe.f_at(c) - omega - mu[0] * c.p - mu[1] * c.n;
        let far = |c: &Composition| {
            let d = |e: &Composition| (c.p - e.p).hypot(c.n - e.n);
            d(&self.alpha) > 0.02 && d(&self.beta) > 0.02
        };
        let mut least = (f64::INFINITY, None);
        for i in 1..k {
            for j in 1..(k - i) {
                let c = Composition {
                    p: i as f64 / k as f64,
                    n: j as f64 / k as f64,
                    s: (k - i - j) as f64 / k as f64,
                };
                let g = gap(&c);
                if g < least.0 && far(&c) {
                    least = (g, Some(c));
                }
            }
        }
        let (mut value, Some(start)) = least else {
            return 0.0;
        };
        // Newton on μ(y) = μ(α) in log-ratio coordinates: the stationary point of f − plane.
        let mut y = start.log_ratios();
        for _ in 0..40 {
            let c = Composition::from_log_ratios(y);
            let m = fe.mu_at(&c);
            let r = [m[0] - mu[0], m[1] - mu[1]];
            let j = hj(fe, &c);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !(det.abs() > 0.0) {
                break;
            }
            let dy = [
                (j[1][1] * r[0] - j[0][1] * r[1]) / det,
                (j[0][0] * r[1] - j[1][0] * r[0]) / det,
            ];
            let big = dy[0].abs().max(dy[1].abs());
            let scale = if big > 2.0 { 2.0 / big } else { 1.0 };
            y = [y[0] - scale * dy[0], y[1] - scale * dy[1]];
            if !(y[0].is_finite() && y[1].is_finite()) {
                break;
            }
            let c = Composition::from_log_ratios(y);
            if far(&c) {
                value = value.min(gap(&c));
            }
            if big < 1e-12 {
                break;
            }
        }
        value
    }
}

/// How a traced family of tie-lines ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FamilyEnd {
    /// The tie-lines shrank to a point: the critical (plait) point, estimated by the midpoint of
    /// the last tie-line (shorter than [`CRITICAL_LENGTH`]).
    Critical([f64; 2]),
    /// Both ends reached an edge (component 0 = P, 1 = S, 2 = N below 1e-10): the tie-line of
    /// a binary subsystem.
    Edge(usize),
    /// The tie-lines stopped being the lower envelope (f dips below their tangent plane
    /// elsewhere): a third phase coexists from here on, the side of a three-phase triangle. The
    /// family's last tie-line is that side, found by bisecting the continuation step to where
    /// the third phase touches the plane.
    ThreePhase,
    /// The continuation stopped otherwise (a vertex, a turning the step control could not
    /// follow, or the step limit).
    Stopped,
}

/// One connected family of tie-lines, ordered along the binodal.
#[derive(Clone, Debug)]
pub struct Family {
    pub tie_lines: Vec<TieLine>,
    pub ends: [FamilyEnd; 2],
}

impl Family {
    /// Whether φ lies in the part of the two-phase region the family's tie-lines sweep: between
    /// two consecutive ones (in one of the two triangles of their quadrilateral).
    pub fn covers(&self, phi: [f64; 2]) -> bool {
        let in_triangle = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
            let cross = |o: [f64; 2], u: [f64; 2], v: [f64; 2]| {
                (u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0])
            };
            let (d1, d2, d3) = (cross(a, b, phi), cross(b, c, phi), cross(c, a, phi));
            let neg = d1 < 0.0 || d2 < 0.0 || d3 < 0.0;
            let pos = d1 > 0.0 || d2 > 0.0 || d3 > 0.0;
            !(neg && pos)
        };
        self.tie_lines.windows(2).any(|w| {
            let (a0, b0, a1, b1) = (
                w[0].alpha.pn(),
                w[0].beta.pn(),
                w[1].alpha.pn(),
                w[1].beta.pn(),
            );
            in_triangle(a0, b0, b1) || in_triangle(a0, b1, a1)
        })
    }
}

/// The phase diagram: binodal families and spinodal points.
#[derive(Clone, Debug)]
pub struct TernaryPhaseDiagram {
    pub families: Vec<Family>,
    /// Points (φ_P, φ_N) with det H = 0, strictly inside the simplex.
    pub spinodal: Vec<[f64; 2]>,
}

/// A tie-line shorter than this ends the continuation at a critical point.
pub const CRITICAL_LENGTH: f64 = 2e-4;
/// A fraction below this in both ends puts a tie-line on an edge.
const EDGE: f64 = 1e-10;

type Vec4 = [f64; 4];
type Mat4 = [[f64; 4]; 4];

/// H·∂φ/∂y at c: with E the entropy Hessian and J = diag(φ) − φφᵀ,
/// E J = diag(1/N_P, 1/N_N) − ν φᵀ + 1 φᵀ/N_S with ν = (1/N_P, 1/N_N): no singular terms.
fn hj(fe: &FloryHugginsTernary, c: &Composition) -> [[f64; 2]; 2] {
    let nu = [1.0 / fe.n_p, 1.0 / fe.n_n];
    let phi = [c.p, c.n];
    let j = c.jacobian_of_log_ratios();
    let q = fe.chi_hessian();
    let mut m = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            let diag = if a == b { nu[a] } else { 0.0 };
            let qj = q[a][0] * j[0][b] + q[a][1] * j[1][b];
            m[a][b] = diag - nu[a] * phi[b] + phi[b] / fe.n_s + qj;
        }
    }
    m
}

fn ends(x: &Vec4) -> (Composition, Composition) {
    (
        Composition::from_log_ratios([x[0], x[1]]),
        Composition::from_log_ratios([x[2], x[3]]),
    )
}

/// The three conditions and their 3×4 Jacobian in y = (y_α, y_β).
fn conditions(fe: &FloryHugginsTernary, x: &Vec4) -> ([f64; 3], [[f64; 4]; 3]) {
    let (a, b) = ends(x);
    let tl = TieLine { alpha: a, beta: b };
    let g = tl.residual(fe);
    let (ha, hb) = (hj(fe, &a), hj(fe, &b));
    let mut jac = [[0.0; 4]; 3];
    for r in 0..2 {
        for k in 0..2 {
            jac[r][k] = ha[r][k];
            jac[r][2 + k] = -hb[r][k];
        }
    }
    // dω/dy = −φᵀ H J.
    for k in 0..2 {
        jac[2][k] = -(a.p * ha[0][k] + a.n * ha[1][k]);
        jac[2][2 + k] = b.p * hb[0][k] + b.n * hb[1][k];
    }
    (g, jac)
}

/// Solve m x = r by Gaussian elimination with partial pivoting; `None` if singular.
fn solve4(mut m: Mat4, mut r: Vec4) -> Option<Vec4> {
    for col in 0..4 {
        let piv = (col..4).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if !(m[piv][col].abs() > 0.0) || !m[piv][col].is_finite() {
            return None;
        }
        m.swap(col, piv);
        r.swap(col, piv);
        let pivot_row = m[col];
        for row in col + 1..4 {
            let f = m[row][col] / pivot_row[col];
            for (a, b) in m[row].iter_mut().zip(&pivot_row).skip(col) {
                *a -= f * b;
            }
            r[row] -= f * r[col];
        }
    }
    let mut x = [0.0; 4];
    for row in (0..4).rev() {
        let mut v = r[row];
        for k in row + 1..4 {
            v -= m[row][k] * x[k];
        }
        x[row] = v / m[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The fourth equation that fixes one tie-line of the family.
enum Extra<'a> {
    /// The line through α and β passes through φ0.
    Through([f64; 2]),
    /// Pseudo-arclength: t·(x − x_pred) = 0.
    Arclength(&'a Vec4, &'a Vec4),
}

/// Newton on the three conditions plus `extra`, with steps in y limited to 4. Converged when
/// the update is below 1e-12 (relative), the residual below 1e-14, or the residual stagnates
/// below 1e-10 (round-off, near a critical point where the Jacobian is nearly singular).
fn newton(
    fe: &FloryHugginsTernary,
    mut x: Vec4,
    extra: &Extra,
    max_iter: usize,
) -> Option<(Vec4, usize)> {
    let mut last_norm = f64::INFINITY;
    for it in 0..max_iter {
        let (g, jg) = conditions(fe, &x);
        let (a, b) = ends(&x);
        let (e, je): (f64, Vec4) = match extra {
            Extra::Through(phi0) => {
                let d = [b.p - a.p, b.n - a.n];
                let r = [phi0[0] - a.p, phi0[1] - a.n];
                let e = d[0] * r[1] - d[1] * r[0];
                // dE/dφ_α and dE/dφ_β, through J = ∂φ/∂y.
                let da = [-r[1] + d[1], -d[0] + r[0]];
                let db = [r[1], -r[0]];
                let (ja, jb) = (a.jacobian_of_log_ratios(), b.jacobian_of_log_ratios());
                (
                    e,
                    [
                        da[0] * ja[0][0] + da[1] * ja[1][0],
                        da[0] * ja[0][1] + da[1] * ja[1][1],
                        db[0] * jb[0][0] + db[1] * jb[1][0],
                        db[0] * jb[0][1] + db[1] * jb[1][1],
                    ],
                )
            }
            Extra::Arclength(t, pred) => (
                (0..4).map(|k| t[k] * (x[k] - pred[k])).sum(),
                [t[0], t[1], t[2], t[3]],
            ),
        };
        let res = [g[0], g[1], g[2], e];
        let norm = res.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        if it > 0 && (norm < 1e-14 || (norm < 1e-10 && norm > 0.5 * last_norm)) {
            return Some((x, it));
        }
        last_norm = norm;
        let m = [jg[0], jg[1], jg[2], je];
        let mut dx = solve4(m, res)?;
        let big = dx.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        if big > 4.0 {
            for v in &mut dx {
                *v *= 4.0 / big;
            }
        }
        let mut small = true;
        for k in 0..4 {
            x[k] -= dx[k];
            small &= dx[k].abs() <= 1e-12 * (1.0 + x[k].abs());
        }
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        if small {
            return Some((x, it + 1));
        }
    }
    None
}

/// The lower hull of (t_i, g_i) (sorted by t): where the sample `k0` lies under a bridge, the
/// bridge's ends and the hull's value at t_k0.
fn bridge_over(t: &[f64], g: &[f64], k0: usize) -> Option<(usize, usize, f64)> {
    let mut hull: Vec<usize> = Vec::with_capacity(64);
    let cross = |o: usize, a: usize, b: usize| {
        (t[a] - t[o]) * (g[b] - g[o]) - (g[a] - g[o]) * (t[b] - t[o])
    };
    for i in 0..t.len() {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], i) <= 0.0 {
            hull.pop();
        }
        hull.push(i);
    }
    let pos = hull.iter().position(|&i| i > k0)?;
    if pos == 0 || hull[pos - 1] == k0 {
        return None;
    }
    let (i, j) = (hull[pos - 1], hull[pos]);
    let w = (t[k0] - t[i]) / (t[j] - t[i]);
    let value = g[i] + w * (g[j] - g[i]);
    // A bridge over a locally convex stretch is round-off, not a second phase.
    (g[k0] - value > 1e-11 * (1.0 + g[k0].abs())).then_some((i, j, value))
}

/// Samples along the line φ0 + t d inside the simplex, dense towards both ends (logistic
/// spacing, down to e^−32 of its length), with t = 0 among them. Returns (t, f, index of t = 0).
fn line_samples(
    fe: &FloryHugginsTernary,
    phi0: &Composition,
    d: [f64; 2],
) -> (Vec<f64>, Vec<f64>, usize) {
    let rates = [d[0], -(d[0] + d[1]), d[1]];
    let at = [phi0.p, phi0.s, phi0.n];
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for (x, r) in at.iter().zip(rates) {
        if r > 0.0 {
            lo = lo.max(-x / r);
        } else if r < 0.0 {
            hi = hi.min(-x / r);
        }
    }
    let m = 3000;
    let mut t: Vec<f64> = (1..m)
        .map(|i| {
            let u = -32.0 + 64.0 * i as f64 / m as f64;
            lo + (hi - lo) / (1.0 + (-u).exp())
        })
        .filter(|&t| t != 0.0)
        .collect();
    t.push(0.0);
    t.sort_by(f64::total_cmp);
    let k0 = t.iter().position(|&v| v == 0.0).unwrap();
    let g = t
        .iter()
        .map(|&tt| {
            let c = Composition {
                p: (phi0.p + tt * rates[0]).max(0.0),
                s: (phi0.s + tt * rates[1]).max(0.0),
                n: (phi0.n + tt * rates[2]).max(0.0),
            };
            fe.f_at(&c)
        })
        .collect();
    (t, g, k0)
}

/// Why no tie-line passes through a composition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OnePhase {
    /// Not strictly inside the simplex.
    Outside,
    /// On the lower convex envelope of f along every line through it: one stable phase. (A
    /// metastable composition lies under a bridge along its tie-line and gets that tie-line.)
    Stable,
    /// Under the envelope, but no two-phase tangent plane was found that lies below f
    /// everywhere: a three-phase region, or a case the solver does not resolve.
    Unresolved,
}

/// The tie-line through φ0, if φ0 lies in a two-phase region.
pub fn tie_line_through(fe: &FloryHugginsTernary, phi0: [f64; 2]) -> Result<TieLine, OnePhase> {
    let c0 = Composition::from_pn(phi0);
    if !c0.is_inside() {
        return Err(OnePhase::Outside);
    }
    let k = 180;
    let mut candidates: Vec<(f64, f64, f64, f64)> = Vec::new(); // (value, θ, t_a, t_b)
    for i in 0..k {
        let theta = std::f64::consts::PI * i as f64 / k as f64;
        let d = [theta.cos(), theta.sin()];
        let (t, g, k0) = line_samples(fe, &c0, d);
        if let Some((a, b, value)) = bridge_over(&t, &g, k0) {
            candidates.push((value, theta, t[a], t[b]));
        }
    }
    if candidates.is_empty() {
        return Err(OnePhase::Stable);
    }
    candidates.sort_by(|x, y| x.0.total_cmp(&y.0));
    for &(_, theta, ta, tb) in candidates.iter().take(6) {
        let d = [theta.cos(), theta.sin()];
        let end = |t: f64| {
            let c = Composition {
                p: (phi0[0] + t * d[0]).max(1e-300),
                s: (c0.s - t * (d[0] + d[1])).max(1e-300),
                n: (phi0[1] + t * d[1]).max(1e-300),
            };
            c.log_ratios()
        };
        let (ya, yb) = (end(ta), end(tb));
        let x0 = [ya[0], ya[1], yb[0], yb[1]];
        let Some((x, _)) = newton(fe, x0, &Extra::Through(phi0), 100) else {
            continue;
        };
        let (alpha, beta) = ends(&x);
        let tl = TieLine { alpha, beta };
        let w = tl.lever(phi0);
        if tl.length() > 1e-7 && w[0] >= -1e-9 && w[1] >= -1e-9 && tl.envelope_gap(fe) > -1e-10 {
            return Ok(order(tl));
        }
    }
    Err(OnePhase::Unresolved)
}

/// α is the end with less polymer.
fn order(tl: TieLine) -> TieLine {
    if tl.alpha.p <= tl.beta.p {
        tl
    } else {
        TieLine {
            alpha: tl.beta,
            beta: tl.alpha,
        }
    }
}

/// The null vector of the 3×4 Jacobian (cofactors), normalised.
fn tangent(j: &[[f64; 4]; 3]) -> Option<Vec4> {
    let det3 = |cols: [usize; 3]| {
        let m = |r: usize, c: usize| j[r][cols[c]];
        m(0, 0) * (m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1))
            - m(0, 1) * (m(1, 0) * m(2, 2) - m(1, 2) * m(2, 0))
            + m(0, 2) * (m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0))
    };
    let t = [
        det3([1, 2, 3]),
        -det3([0, 2, 3]),
        det3([0, 1, 3]),
        -det3([0, 1, 2]),
    ];
    let norm = t.iter().map(|v| v * v).sum::<f64>().sqrt();
    (norm > 0.0 && norm.is_finite()).then(|| t.map(|v| v / norm))
}

/// Follow the family from `start` in the direction `sign` (±1 along the tangent).
fn trace(fe: &FloryHugginsTernary, start: &TieLine, sign: f64) -> (Vec<TieLine>, FamilyEnd) {
    let ya = start.alpha.log_ratios();
    let yb = start.beta.log_ratios();
    let mut x: Vec4 = [ya[0], ya[1], yb[0], yb[1]];
    let Some(mut t) = tangent(&conditions(fe, &x).1) else {
        return (Vec::new(), FamilyEnd::Stopped);
    };
    t = t.map(|v| v * sign);
    let mut h = 0.02;
    let (h_min, h_max) = (1e-9, 0.5);
    let mut out = Vec::new();
    let mut length = start.length();
    let stalled = |out: Vec<TieLine>, length: f64| {
        // Stuck on a short tie-line: the Jacobian degenerates as the ends merge.
        match out.last() {
            Some(l) if length < 20.0 * CRITICAL_LENGTH => {
                let mid = [0.5 * (l.alpha.p + l.beta.p), 0.5 * (l.alpha.n + l.beta.n)];
                (out, FamilyEnd::Critical(mid))
            }
            _ => (out, FamilyEnd::Stopped),
        }
    };
    for _ in 0..6000 {
        if h < h_min {
            return stalled(out, length);
        }
        let pred: Vec4 = std::array::from_fn(|k| x[k] + h * t[k]);
        let step = newton(fe, pred, &Extra::Arclength(&t, &pred), 12);
        let Some((xn, its)) = step else {
            h *= 0.5;
            continue;
        };
        let (a0, b0) = ends(&x);
        let (a1, b1) = ends(&xn);
        let moved = (a1.p - a0.p)
            .abs()
            .max((a1.n - a0.n).abs())
            .max((b1.p - b0.p).abs())
            .max((b1.n - b0.n).abs());
        let tl = TieLine {
            alpha: a1,
            beta: b1,
        };
        let new_length = tl.length();
        let Some(mut tn) = tangent(&conditions(fe, &xn).1) else {
            h *= 0.5;
            continue;
        };
        let dot: f64 = (0..4).map(|k| tn[k] * t[k]).sum();
        if dot < 0.0 {
            tn = tn.map(|v| -v);
        }
        // Small steps in the compositions, no jump to another branch, and a gentle approach to
        // the critical point.
        if moved > 0.02 || dot.abs() < 0.95 || new_length < 0.5 * length {
            h *= 0.5;
            continue;
        }
        if tl.envelope_gap_on(fe, 150) < -1e-12 {
            // A third phase dips below the tangent plane: bisect the step to where it touches.
            let (mut lo, mut hi) = (0.0, h);
            let mut last = None;
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                let pred: Vec4 = std::array::from_fn(|k| x[k] + mid * t[k]);
                match newton(fe, pred, &Extra::Arclength(&t, &pred), 20) {
                    Some((xm, _)) => {
                        let (a, b) = ends(&xm);
                        let tm = TieLine { alpha: a, beta: b };
                        if tm.envelope_gap_on(fe, 150) < -1e-12 {
                            hi = mid;
                        } else {
                            lo = mid;
                            last = Some(tm);
                        }
                    }
                    None => hi = mid,
                }
                if hi - lo < 1e-10 {
                    break;
                }
            }
            out.extend(last);
            return (out, FamilyEnd::ThreePhase);
        }
        x = xn;
        t = tn;
        length = new_length;
        out.push(tl);
        if new_length < CRITICAL_LENGTH {
            let mid = [0.5 * (a1.p + b1.p), 0.5 * (a1.n + b1.n)];
            return (out, FamilyEnd::Critical(mid));
        }
        let (fa, fb) = ([a1.p, a1.s, a1.n], [b1.p, b1.s, b1.n]);
        if let Some(i) = (0..3).find(|&i| fa[i] < EDGE && fb[i] < EDGE) {
            return (out, FamilyEnd::Edge(i));
        }
        if x.iter().any(|v| v.abs() > 300.0) {
            return (out, FamilyEnd::Stopped);
        }
        if its <= 3 {
            h = (1.5 * h).min(h_max);
        }
    }
    stalled(out, length)
}

impl TernaryPhaseDiagram {
    /// The binodal families and the spinodal of `fe`. Empty families when f is convex.
    pub fn of(fe: &FloryHugginsTernary) -> TernaryPhaseDiagram {
        let spinodal = spinodal(fe, 300);
        let mut families: Vec<Family> = Vec::new();
        // Seeds in a two-phase region already traced lie between two of its tie-lines; seeds
        // near one that found no tie-line (a three-phase region) are not tried again.
        let mut failed: Vec<[f64; 2]> = Vec::new();
        for seed in unstable_seeds(fe, 60) {
            if families.iter().any(|f| f.covers(seed))
                || failed
                    .iter()
                    .any(|q| (q[0] - seed[0]).hypot(q[1] - seed[1]) < 0.08)
            {
                continue;
            }
            let Ok(start) = tie_line_through(fe, seed) else {
                failed.push(seed);
                continue;
            };
            let (mut back, end0) = trace(fe, &start, -1.0);
            let (fwd, end1) = trace(fe, &start, 1.0);
            back.reverse();
            back.push(start);
            back.extend(fwd);
            families.push(Family {
                tie_lines: back,
                ends: [end0, end1],
            });
        }
        TernaryPhaseDiagram { families, spinodal }
    }

    /// Every tie-line of every family.
    pub fn tie_lines(&self) -> impl Iterator<Item = &TieLine> {
        self.families.iter().flat_map(|f| f.tie_lines.iter())
    }

    /// The critical points where families end.
    pub fn critical_points(&self) -> Vec<[f64; 2]> {
        self.families
            .iter()
            .flat_map(|f| f.ends)
            .filter_map(|e| match e {
                FamilyEnd::Critical(c) => Some(c),
                _ => None,
            })
            .collect()
    }
}

/// The unstable points of a triangular grid with `k` divisions per side, the most unstable
/// (least eigenvalue of H) first.
fn unstable_seeds(fe: &FloryHugginsTernary, k: usize) -> Vec<[f64; 2]> {
    let mut seeds: Vec<(f64, [f64; 2])> = Vec::new();
    for i in 1..k {
        for j in 1..(k - i) {
            let phi = [i as f64 / k as f64, j as f64 / k as f64];
            let st = stability(fe, phi);
            if st.unstable() {
                seeds.push((st.eigenvalues[0], phi));
            }
        }
    }
    seeds.sort_by(|a, b| a.0.total_cmp(&b.0));
    seeds.into_iter().map(|s| s.1).collect()
}

/// Points (φ_P, φ_N) of the spinodal: zeros of φ_P φ_S φ_N det H along `k − 1` lines parallel
/// to each edge (constant φ_P, constant φ_N, constant φ_S), each sampled at 1000 points.
pub fn spinodal(fe: &FloryHugginsTernary, k: usize) -> Vec<[f64; 2]> {
    let m = 1000;
    let mut points = Vec::new();
    for family in 0..3 {
        for i in 1..k {
            let fixed = i as f64 / k as f64;
            let free = 1.0 - fixed;
            // Along the line: u ∈ (0, 1) splits the free fraction between the two others.
            let at = |u: f64| -> Composition {
                let (x, y) = (u * free, (1.0 - u) * free);
                match family {
                    0 => Composition {
                        p: fixed,
                        n: x,
                        s: y,
                    },
                    1 => Composition {
                        n: fixed,
                        p: x,
                        s: y,
                    },
                    _ => Composition {
                        s: fixed,
                        p: x,
                        n: y,
                    },
                }
            };
            let d = |u: f64| fe.spinodal_polynomial_at(&at(u));
            let mut u0 = 0.5 / m as f64;
            let mut d0 = d(u0);
            for q in 1..m {
                let u1 = (q as f64 + 0.5) / m as f64;
                let d1 = d(u1);
                if (d0 < 0.0) != (d1 < 0.0) {
                    let (mut a, mut b) = (u0, u1);
                    let neg_a = d0 < 0.0;
                    for _ in 0..80 {
                        let mid = 0.5 * (a + b);
                        if mid <= a || mid >= b {
                            break;
                        }
                        if (d(mid) < 0.0) == neg_a {
                            a = mid
                        } else {
                            b = mid
                        }
                    }
                    // The end with the smaller |D|.
                    let u = if d(a).abs() <= d(b).abs() { a } else { b };
                    let c = at(u);
                    points.push([c.p, c.n]);
                }
                u0 = u1;
                d0 = d1;
            }
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn nips() -> FloryHugginsTernary {
        FloryHugginsTernary {
            n_p: 20.0,
            n_s: 1.0,
            n_n: 1.0,
            chi_ps: 0.4,
            chi_pn: 1.2,
            chi_sn: 0.5,
        }
    }

    #[test]
    fn lever_rule_recovers_the_overall_composition() {
        let tl = TieLine {
            alpha: Composition::from_pn([0.01, 0.6]),
            beta: Composition::from_pn([0.5, 0.3]),
        };
        let phi0 = [0.01 + 0.25 * 0.49, 0.6 - 0.25 * 0.3];
        let w = tl.lever(phi0);
        assert!(
            (w[0] - 0.75).abs() < 1e-12 && (w[1] - 0.25).abs() < 1e-12,
            "{w:?}"
        );
    }

    #[test]
    fn a_tie_line_satisfies_the_common_tangent_plane() {
        let fe = nips();
        let phi0 = [0.2, 0.5];
        assert!(stability(&fe, phi0).unstable());
        let tl = tie_line_through(&fe, phi0).expect("two-phase");
        let r = tl.residual(&fe);
        assert!(r.iter().all(|v| v.abs() < 1e-12), "{r:?}");
        let w = tl.lever(phi0);
        assert!(w[0] > 0.0 && w[1] > 0.0);
        // φ0 lies on the segment αβ.
        let back = [
            w[0] * tl.alpha.p + w[1] * tl.beta.p,
            w[0] * tl.alpha.n + w[1] * tl.beta.n,
        ];
        assert!((back[0] - phi0[0]).abs() < 1e-12 && (back[1] - phi0[1]).abs() < 1e-12);
        assert!(tl.envelope_gap(&fe) > -1e-10);
        // A solvent-rich mixture far from the non-solvent is one stable phase.
        assert_eq!(
            tie_line_through(&fe, [0.1, 0.05]).unwrap_err(),
            OnePhase::Stable
        );
        assert_eq!(
            tie_line_through(&fe, [0.6, 0.4]).unwrap_err(),
            OnePhase::Outside
        );
    }

    #[test]
    fn the_binodal_ends_at_a_critical_point_and_on_the_polymer_non_solvent_edge() {
        let fe = nips();
        let pd = TernaryPhaseDiagram::of(&fe);
        assert_eq!(
            pd.families.len(),
            1,
            "{:?}",
            pd.families.iter().map(|f| f.ends).collect::<Vec<_>>()
        );
        let f = &pd.families[0];
        let mut ends = f.ends.to_vec();
        ends.sort_by_key(|e| matches!(e, FamilyEnd::Edge(_)));
        assert!(matches!(ends[0], FamilyEnd::Critical(_)), "{ends:?}");
        assert_eq!(ends[1], FamilyEnd::Edge(1), "{ends:?}");
        for tl in &f.tie_lines {
            assert!(tl.residual(&fe).iter().all(|v| v.abs() < 1e-10));
        }
        // The critical point lies on the spinodal: det H ≈ 0 there.
        let crit = pd.critical_points()[0];
        let st = stability(&fe, crit);
        assert!(st.eigenvalues[0].abs() < 1e-2, "{crit:?}: {st:?}");
        assert!(!pd.spinodal.is_empty());
    }
}
