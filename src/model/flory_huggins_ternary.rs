//! Ternary Flory–Huggins for polymer (P), solvent (S) and non-solvent (N), the model of
//! non-solvent induced phase separation (issue #11). Volume fractions φ_P + φ_S + φ_N = 1; the
//! independent fields are (φ_P, φ_N) and φ_S = 1 − φ_P − φ_N. Per unit volume, in units of kBT per
//! lattice site volume v:
//!
//! ```text
//! f = φ_P ln φ_P / N_P + φ_S ln φ_S / N_S + φ_N ln φ_N / N_N
//!   + χ_PS φ_P φ_S + χ_PN φ_P φ_N + χ_SN φ_S φ_N
//! ```
//!
//! Derivatives are taken with φ_S eliminated, so the gradient is the pair of exchange chemical
//! potentials against the solvent, μ_a = ∂f/∂φ_a − ∂f/∂φ_S (a = P, N), and the Hessian is 2×2.
//!
//! The convex–concave split of the convex-splitting scheme: after eliminating φ_S the χ part is a
//! quadratic with the constant Hessian Q = [[−2χ_PS, b], [b, −2χ_SN]], b = χ_PN − χ_PS − χ_SN.
//! It is concave only if Q is negative semi-definite (χ_PS ≥ 0, χ_SN ≥ 0, 4 χ_PS χ_SN ≥ b²); where
//! it is not, A(φ_P² + φ_N²) with A = max(0, λ_max(Q))/2 moves from the concave to the convex
//! part: f_vex = entropy + A|φ|² (convex, singular on the simplex's edges), f_cave = χ part − A|φ|²
//! (concave).

use crate::error::Result;
use crate::validate::{finite, positive};
use serde::{Deserialize, Serialize};

/// A composition with all three fractions, φ_P + φ_S + φ_N = 1. Kept together so that a fraction
/// close to 0 keeps its relative precision (1 − φ_P − φ_N would lose it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Composition {
    pub p: f64,
    pub s: f64,
    pub n: f64,
}

/// −ln of the smallest fraction `Composition::from_log_ratios` makes: e^−700 is still a normal
/// number.
const SMALLEST_LOG: f64 = 700.0;

impl Composition {
    /// From the independent fields (φ_P, φ_N).
    pub fn from_pn(phi: [f64; 2]) -> Composition {
        Composition {
            p: phi[0],
            s: 1.0 - phi[0] - phi[1],
            n: phi[1],
        }
    }

    /// From the log-ratios y = (ln φ_P/φ_S, ln φ_N/φ_S): every finite y ∈ R² is a composition
    /// strictly inside the simplex, each fraction to full relative precision down to about
    /// e^−`SMALLEST_LOG` (1e-304), where it is held so that no fraction underflows to zero.
    pub fn from_log_ratios(y: [f64; 2]) -> Composition {
        let m = y[0].max(y[1]).max(0.0);
        let e = |x: f64| x.max(-SMALLEST_LOG).exp();
        let (ep, en, es) = (e(y[0] - m), e(y[1] - m), e(-m));
        let sum = ep + en + es;
        Composition {
            p: ep / sum,
            s: es / sum,
            n: en / sum,
        }
    }

    /// (ln φ_P/φ_S, ln φ_N/φ_S).
    pub fn log_ratios(&self) -> [f64; 2] {
        [(self.p / self.s).ln(), (self.n / self.s).ln()]
    }

    /// (φ_P, φ_N).
    pub fn pn(&self) -> [f64; 2] {
        [self.p, self.n]
    }

    /// Strictly inside the simplex: every fraction in (0, 1).
    pub fn is_inside(&self) -> bool {
        [self.p, self.s, self.n].iter().all(|&x| x > 0.0 && x < 1.0)
    }

    /// d(φ_P, φ_N)/d(y_P, y_N) for the log-ratios y: [[φ_P(1−φ_P), −φ_P φ_N], [−φ_P φ_N, φ_N(1−φ_N)]].
    pub fn jacobian_of_log_ratios(&self) -> [[f64; 2]; 2] {
        let (p, n) = (self.p, self.n);
        [[p * (self.s + n), -p * n], [-p * n, n * (self.s + p)]]
    }
}

/// The ternary Flory–Huggins free energy: chain lengths and interaction parameters (the scene's
/// `[model]` keys `n_p, n_s, n_n, chi_ps, chi_pn, chi_sn`).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct FloryHugginsTernary {
    /// Chain length of the polymer, in lattice sites.
    pub n_p: f64,
    /// Molar volume of the solvent, in lattice sites.
    pub n_s: f64,
    /// Molar volume of the non-solvent, in lattice sites.
    pub n_n: f64,
    pub chi_ps: f64,
    pub chi_pn: f64,
    pub chi_sn: f64,
}

/// The eigenvalues (ascending) of the symmetric 2×2 matrix m.
pub fn symmetric_eigenvalues(m: [[f64; 2]; 2]) -> [f64; 2] {
    let mean = 0.5 * (m[0][0] + m[1][1]);
    let half = 0.5 * (m[0][0] - m[1][1]);
    // Not `hypot`: the stepping calls this for every particle, and these entries are far from
    // overflow.
    let r = (half * half + m[0][1] * m[0][1]).sqrt();
    // The smaller one from the product, where the sum cancels.
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if mean >= 0.0 {
        let hi = mean + r;
        [if hi != 0.0 { det / hi } else { mean - r }, hi]
    } else {
        let lo = mean - r;
        [lo, if lo != 0.0 { det / lo } else { mean + r }]
    }
}

/// x ln x / N, continued by 0 at x = 0.
fn entropy_term(x: f64, n: f64) -> f64 {
    if x > 0.0 {
        x * x.ln() / n
    } else {
        0.0
    }
}

impl FloryHugginsTernary {
    /// Chain lengths > 0, interaction parameters finite (a negative χ is physical: attraction).
    pub(crate) fn validate(&self) -> Result<()> {
        for (v, key) in [
            (self.n_p, "model.n_p"),
            (self.n_s, "model.n_s"),
            (self.n_n, "model.n_n"),
        ] {
            positive(v, key)?;
        }
        for (v, key) in [
            (self.chi_ps, "model.chi_ps"),
            (self.chi_pn, "model.chi_pn"),
            (self.chi_sn, "model.chi_sn"),
        ] {
            finite(v, key)?;
        }
        Ok(())
    }

    /// b = χ_PN − χ_PS − χ_SN, the off-diagonal of the χ part's Hessian.
    pub fn b(&self) -> f64 {
        self.chi_pn - self.chi_ps - self.chi_sn
    }

    // ---- on the independent fields (φ_P, φ_N) ----

    /// f(φ_P, φ_N).
    pub fn f(&self, phi: [f64; 2]) -> f64 {
        self.f_at(&Composition::from_pn(phi))
    }

    /// The exchange potentials (μ_P, μ_N) = (∂f/∂φ_P, ∂f/∂φ_N) at fixed φ_P + φ_S + φ_N = 1.
    pub fn mu(&self, phi: [f64; 2]) -> [f64; 2] {
        self.mu_at(&Composition::from_pn(phi))
    }

    /// The 2×2 Hessian of f(φ_P, φ_N).
    pub fn hessian(&self, phi: [f64; 2]) -> [[f64; 2]; 2] {
        self.hessian_at(&Composition::from_pn(phi))
    }

    // ---- on a composition with all three fractions ----

    /// The entropy (mixing) part Σ φ_i ln φ_i / N_i.
    pub fn entropy_at(&self, c: &Composition) -> f64 {
        entropy_term(c.p, self.n_p) + entropy_term(c.s, self.n_s) + entropy_term(c.n, self.n_n)
    }

    /// The interaction part χ_PS φ_P φ_S + χ_PN φ_P φ_N + χ_SN φ_S φ_N.
    pub fn interaction_at(&self, c: &Composition) -> f64 {
        self.chi_ps * c.p * c.s + self.chi_pn * c.p * c.n + self.chi_sn * c.s * c.n
    }

    pub fn f_at(&self, c: &Composition) -> f64 {
        self.entropy_at(c) + self.interaction_at(c)
    }

    /// The entropy part's exchange potentials.
    pub fn entropy_mu_at(&self, c: &Composition) -> [f64; 2] {
        let ds = (c.s.ln() + 1.0) / self.n_s;
        [
            (c.p.ln() + 1.0) / self.n_p - ds,
            (c.n.ln() + 1.0) / self.n_n - ds,
        ]
    }

    /// The interaction part's exchange potentials.
    pub fn interaction_mu_at(&self, c: &Composition) -> [f64; 2] {
        [
            self.chi_ps * (c.s - c.p) + (self.chi_pn - self.chi_sn) * c.n,
            self.chi_sn * (c.s - c.n) + (self.chi_pn - self.chi_ps) * c.p,
        ]
    }

    pub fn mu_at(&self, c: &Composition) -> [f64; 2] {
        let (e, i) = (self.entropy_mu_at(c), self.interaction_mu_at(c));
        [e[0] + i[0], e[1] + i[1]]
    }

    /// The entropy part's Hessian: [[1/(N_P φ_P) + 1/(N_S φ_S), 1/(N_S φ_S)], [.., 1/(N_N φ_N) + 1/(N_S φ_S)]],
    /// positive definite inside the simplex.
    pub fn entropy_hessian_at(&self, c: &Composition) -> [[f64; 2]; 2] {
        let cs = 1.0 / (self.n_s * c.s);
        [
            [1.0 / (self.n_p * c.p) + cs, cs],
            [cs, 1.0 / (self.n_n * c.n) + cs],
        ]
    }

    /// The interaction part's Hessian, a constant: [[−2χ_PS, b], [b, −2χ_SN]].
    pub fn chi_hessian(&self) -> [[f64; 2]; 2] {
        let b = self.b();
        [[-2.0 * self.chi_ps, b], [b, -2.0 * self.chi_sn]]
    }

    pub fn hessian_at(&self, c: &Composition) -> [[f64; 2]; 2] {
        let (e, q) = (self.entropy_hessian_at(c), self.chi_hessian());
        [
            [e[0][0] + q[0][0], e[0][1] + q[0][1]],
            [e[1][0] + q[1][0], e[1][1] + q[1][1]],
        ]
    }

    /// det H, in the form where the 1/(N_S φ_S)² terms cancel exactly:
    /// a d − b² + (a + d − 2b)/(N_S φ_S) with a = 1/(N_P φ_P) − 2χ_PS, d = 1/(N_N φ_N) − 2χ_SN.
    pub fn hessian_det_at(&self, c: &Composition) -> f64 {
        let a = 1.0 / (self.n_p * c.p) - 2.0 * self.chi_ps;
        let d = 1.0 / (self.n_n * c.n) - 2.0 * self.chi_sn;
        let b = self.b();
        a * d - b * b + (a + d - 2.0 * b) / (self.n_s * c.s)
    }

    /// φ_P φ_S φ_N det H: a cubic polynomial in (φ_P, φ_N), bounded on the simplex, with the sign
    /// of det H inside it. Its zero set inside the simplex is the spinodal.
    pub fn spinodal_polynomial_at(&self, c: &Composition) -> f64 {
        let (p, s, n) = (c.p, c.s, c.n);
        let ap = 1.0 / self.n_p - 2.0 * self.chi_ps * p; // p a
        let dn = 1.0 / self.n_n - 2.0 * self.chi_sn * n; // n d
        let b = self.b();
        s * ap * dn - b * b * p * n * s + (n * ap + p * dn - 2.0 * b * p * n) / self.n_s
    }

    /// The grand potential density f − μ·φ, equal in coexisting phases.
    pub fn grand_potential_at(&self, c: &Composition) -> f64 {
        let mu = self.mu_at(c);
        self.f_at(c) - mu[0] * c.p - mu[1] * c.n
    }

    // ---- the convex–concave split ----

    /// The constant A ≥ 0 that makes Q − 2A·I negative semi-definite: max(0, λ_max(Q))/2, 0 when
    /// the χ part is concave already (4 χ_PS χ_SN ≥ b² with χ_PS, χ_SN ≥ 0).
    pub fn stabilization(&self) -> f64 {
        0.5 * symmetric_eigenvalues(self.chi_hessian())[1].max(0.0)
    }

    /// The split with A worked out once: A is an eigenvalue, and the stepping evaluates the split
    /// at every particle of every Newton iteration.
    pub fn split(&self) -> Split<'_> {
        Split {
            fe: self,
            a: self.stabilization(),
        }
    }
}

/// The convex–concave split f = f_vex + f_cave of a `FloryHugginsTernary`, with its A.
#[derive(Clone, Copy, Debug)]
pub struct Split<'a> {
    fe: &'a FloryHugginsTernary,
    /// `FloryHugginsTernary::stabilization`.
    pub a: f64,
}

impl Split<'_> {
    /// f_vex = entropy + A(φ_P² + φ_N²): convex, singular on the edges (implicit).
    pub fn vex_f_at(&self, c: &Composition) -> f64 {
        self.fe.entropy_at(c) + self.a * (c.p * c.p + c.n * c.n)
    }

    pub fn vex_mu_at(&self, c: &Composition) -> [f64; 2] {
        let e = self.fe.entropy_mu_at(c);
        [e[0] + 2.0 * self.a * c.p, e[1] + 2.0 * self.a * c.n]
    }

    /// Positive definite inside the simplex.
    pub fn vex_hessian_at(&self, c: &Composition) -> [[f64; 2]; 2] {
        let mut h = self.fe.entropy_hessian_at(c);
        h[0][0] += 2.0 * self.a;
        h[1][1] += 2.0 * self.a;
        h
    }

    /// f_cave = χ part − A(φ_P² + φ_N²): concave (explicit).
    pub fn cave_f_at(&self, c: &Composition) -> f64 {
        self.fe.interaction_at(c) - self.a * (c.p * c.p + c.n * c.n)
    }

    pub fn cave_mu_at(&self, c: &Composition) -> [f64; 2] {
        let i = self.fe.interaction_mu_at(c);
        [i[0] - 2.0 * self.a * c.p, i[1] - 2.0 * self.a * c.n]
    }

    /// The constant Hessian of f_cave, Q − 2A·I: negative semi-definite.
    pub fn cave_hessian(&self) -> [[f64; 2]; 2] {
        let mut q = self.fe.chi_hessian();
        q[0][0] -= 2.0 * self.a;
        q[1][1] -= 2.0 * self.a;
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn models() -> Vec<FloryHugginsTernary> {
        vec![
            // NIPS-like: polymer immiscible with the non-solvent only.
            FloryHugginsTernary {
                n_p: 20.0,
                n_s: 1.0,
                n_n: 1.0,
                chi_ps: 0.4,
                chi_pn: 1.2,
                chi_sn: 0.5,
            },
            // A χ part that is not concave (b² > 4 χ_PS χ_SN), and a negative χ.
            FloryHugginsTernary {
                n_p: 5.0,
                n_s: 2.0,
                n_n: 0.7,
                chi_ps: -0.3,
                chi_pn: 2.5,
                chi_sn: 0.1,
            },
        ]
    }

    const POINTS: [[f64; 2]; 6] = [
        [0.2, 0.3],
        [0.05, 0.9],
        [0.6, 0.1],
        [1e-3, 0.5],
        [0.33, 0.33],
        [0.1, 1e-3],
    ];

    /// Central differences of f along (φ_P, φ_N) with φ_S = 1 − φ_P − φ_N: the exchange potentials.
    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        for fe in models() {
            for phi in POINTS {
                let h = 1e-6 * phi[0].min(phi[1]).min(1.0 - phi[0] - phi[1]);
                let mu = fe.mu(phi);
                let hess = fe.hessian(phi);
                for a in 0..2 {
                    let mut up = phi;
                    let mut dn = phi;
                    up[a] += h;
                    dn[a] -= h;
                    let d1 = (fe.f(up) - fe.f(dn)) / (2.0 * h);
                    assert!(
                        (d1 - mu[a]).abs() < 1e-5 * (1.0 + mu[a].abs()),
                        "μ[{a}] at {phi:?}: {d1} vs {}",
                        mu[a]
                    );
                    let (mu_up, mu_dn) = (fe.mu(up), fe.mu(dn));
                    for b in 0..2 {
                        let d2 = (mu_up[b] - mu_dn[b]) / (2.0 * h);
                        assert!(
                            (d2 - hess[a][b]).abs() < 1e-6 * (1.0 + hess[a][b].abs()),
                            "H[{a}][{b}] at {phi:?}: {d2} vs {}",
                            hess[a][b]
                        );
                    }
                }
                assert_eq!(hess[0][1], hess[1][0]);
                let c = Composition::from_pn(phi);
                let det = hess[0][0] * hess[1][1] - hess[0][1] * hess[1][0];
                assert!((fe.hessian_det_at(&c) - det).abs() < 1e-9 * (1.0 + det.abs()));
                let poly = fe.spinodal_polynomial_at(&c);
                assert!((poly - c.p * c.s * c.n * det).abs() < 1e-10 * (1.0 + poly.abs()));
                let ev = symmetric_eigenvalues(hess);
                assert!((ev[0] * ev[1] - det).abs() < 1e-9 * (1.0 + det.abs()));
                assert!((ev[0] + ev[1] - hess[0][0] - hess[1][1]).abs() < 1e-9 * (1.0 + ev[1]));
            }
        }
    }

    /// The exchange potentials are the differences of the three-component partial derivatives
    /// of f written symmetrically in (φ_P, φ_S, φ_N): an independent form of the same gradient.
    #[test]
    fn exchange_potentials_are_differences_against_the_solvent() {
        for fe in models() {
            for phi in POINTS {
                let Composition { p, s, n } = Composition::from_pn(phi);
                let dp = (p.ln() + 1.0) / fe.n_p + fe.chi_ps * s + fe.chi_pn * n;
                let ds = (s.ln() + 1.0) / fe.n_s + fe.chi_ps * p + fe.chi_sn * n;
                let dn = (n.ln() + 1.0) / fe.n_n + fe.chi_pn * p + fe.chi_sn * s;
                let mu = fe.mu(phi);
                assert!((mu[0] - (dp - ds)).abs() < 1e-12 * (1.0 + mu[0].abs()));
                assert!((mu[1] - (dn - ds)).abs() < 1e-12 * (1.0 + mu[1].abs()));
            }
        }
    }

    #[test]
    fn convex_split_adds_up_and_has_the_right_curvature() {
        for fe in models() {
            let a = fe.stabilization();
            let q = fe.chi_hessian();
            let concave = q[0][0] <= 0.0 && q[1][1] <= 0.0 && q[0][0] * q[1][1] >= q[0][1].powi(2);
            assert_eq!(a == 0.0, concave, "{fe:?}: A = {a}");
            let cave = symmetric_eigenvalues(fe.split().cave_hessian());
            assert!(cave[1] <= 1e-12, "f_cave concave: {cave:?}");
            if a > 0.0 {
                assert!(cave[1].abs() < 1e-12, "A is the least that works: {cave:?}");
            }
            for phi in POINTS {
                let c = Composition::from_pn(phi);
                assert!(
                    (fe.split().vex_f_at(&c) + fe.split().cave_f_at(&c) - fe.f_at(&c)).abs()
                        < 1e-13
                );
                let (v, k, mu) = (
                    fe.split().vex_mu_at(&c),
                    fe.split().cave_mu_at(&c),
                    fe.mu_at(&c),
                );
                for i in 0..2 {
                    assert!((v[i] + k[i] - mu[i]).abs() < 1e-12 * (1.0 + mu[i].abs()));
                }
                let (vh, kh, h) = (
                    fe.split().vex_hessian_at(&c),
                    fe.split().cave_hessian(),
                    fe.hessian_at(&c),
                );
                for i in 0..2 {
                    for j in 0..2 {
                        assert!(
                            (vh[i][j] + kh[i][j] - h[i][j]).abs() < 1e-12 * (1.0 + h[i][j].abs())
                        );
                    }
                }
                assert!(
                    symmetric_eigenvalues(vh)[0] > 0.0,
                    "f_vex convex at {phi:?}"
                );
                // f_cave's gradient has the constant Hessian: a finite difference is exact.
                let d = 1e-3;
                let up = fe
                    .split()
                    .cave_mu_at(&Composition::from_pn([phi[0] + d, phi[1]]));
                let lo = fe
                    .split()
                    .cave_mu_at(&Composition::from_pn([phi[0] - d, phi[1]]));
                assert!(((up[0] - lo[0]) / (2.0 * d) - kh[0][0]).abs() < 1e-9);
                assert!(((up[1] - lo[1]) / (2.0 * d) - kh[1][0]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn log_ratios_round_trip_to_full_relative_precision() {
        for y in [[0.0, 0.0], [-40.0, 3.0], [30.0, -600.0], [600.0, 590.0]] {
            let c = Composition::from_log_ratios(y);
            assert!((c.p + c.s + c.n - 1.0).abs() < 1e-15);
            let back = c.log_ratios();
            assert!(
                (back[0] - y[0]).abs() < 1e-9 && (back[1] - y[1]).abs() < 1e-9,
                "{y:?}: {back:?}"
            );
        }
        // Beyond e^−700 a fraction is held there, never zero.
        for y in [[800.0, 0.0], [-900.0, -2000.0], [1e300, -1e300]] {
            let c = Composition::from_log_ratios(y);
            assert!(c.p > 0.0 && c.s > 0.0 && c.n > 0.0, "{y:?}: {c:?}");
        }
        let c = Composition::from_pn([0.2, 0.3]);
        let j = c.jacobian_of_log_ratios();
        let y = c.log_ratios();
        let h = 1e-6;
        let up = Composition::from_log_ratios([y[0] + h, y[1]]);
        let dn = Composition::from_log_ratios([y[0] - h, y[1]]);
        assert!(((up.p - dn.p) / (2.0 * h) - j[0][0]).abs() < 1e-9);
        assert!(((up.n - dn.n) / (2.0 * h) - j[1][0]).abs() < 1e-9);
    }
}
