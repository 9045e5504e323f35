//! Variable (degenerate) mobility M(c) = m0 c(1−c): the SPH operator of the seed's Eq. 17 against
//! a sum written out here, exact mass conservation, the linear growth rate, and the scene keys.

mod common;
use common::{scene, sphch};
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::run::stepper;
use sphch::scene::Scene;
use std::f64::consts::PI;

const DEGENERATE: &str = "model.mobility={ kind = \"degenerate\", m0 = 1.0 }";

/// dW/dr of the 2D quintic spline with support `support` (Morris et al.: h = support/3,
/// σ = 7/(478π h²)), written out independently of the library.
fn dw_dr(r: f64, support: f64) -> f64 {
    let h = support / 3.0;
    let q = r / h;
    let sigma = 7.0 / (478.0 * PI * h * h);
    let p4 = |x: f64| if x > 0.0 { x.powi(4) } else { 0.0 };
    -5.0 * sigma / h * (p4(3.0 - q) - 6.0 * p4(2.0 - q) + 15.0 * p4(1.0 - q))
}

fn w(r: f64, support: f64) -> f64 {
    let h = support / 3.0;
    let q = r / h;
    let sigma = 7.0 / (478.0 * PI * h * h);
    let p5 = |x: f64| if x > 0.0 { x.powi(5) } else { 0.0 };
    sigma * (p5(3.0 - q) - 6.0 * p5(2.0 - q) + 15.0 * p5(1.0 - q))
}

/// A small free-surface lattice and what the hand sums need: positions, support, Shepard volumes.
struct Hand {
    x: Vec<[f64; 2]>,
    support: f64,
    volume: Vec<f64>,
}

impl Hand {
    fn new(nx: usize, ny: usize, spacing: f64) -> Hand {
        let x: Vec<[f64; 2]> = (0..nx * ny)
            .map(|i| {
                [
                    ((i % nx) as f64 + 0.5) * spacing,
                    ((i / nx) as f64 + 0.5) * spacing,
                ]
            })
            .collect();
        let support = 3.1 * spacing;
        // Shepard (Eqs. 9–10) with uniform masses m = ρ0 V0 and starting volumes V0.
        let v0 = spacing * spacing;
        let volume = (0..x.len())
            .map(|j| {
                let (mut num, mut den) = (0.0, 0.0);
                for k in 0..x.len() {
                    let wk = w(dist(x[j], x[k]), support);
                    num += v0 * wk;
                    den += v0 * wk;
                }
                v0 / (num / den)
            })
            .collect();
        Hand { x, support, volume }
    }

    /// Eq. 17 at particle i: `Σ_j V_j (M_i + M_j) x_ij·∇_iW_ij / x_ij² (μ_i − μ_j)`, with
    /// `∇_iW_ij = W'(r) x_ij / r` built from the positions.
    fn div_m_grad(&self, i: usize, m: &[f64], mu: &[f64]) -> f64 {
        let mut sum = 0.0;
        for j in 0..self.x.len() {
            let xij = [self.x[i][0] - self.x[j][0], self.x[i][1] - self.x[j][1]];
            let r = (xij[0] * xij[0] + xij[1] * xij[1]).sqrt();
            if r == 0.0 || r >= self.support {
                continue;
            }
            let grad = [
                dw_dr(r, self.support) * xij[0] / r,
                dw_dr(r, self.support) * xij[1] / r,
            ];
            let dot = xij[0] * grad[0] + xij[1] * grad[1];
            sum += self.volume[j] * (m[i] + m[j]) * dot / (r * r) * (mu[i] - mu[j]);
        }
        sum
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn free_surface_scene(nx: usize, ny: usize, spacing: f64, extra: &[&str]) -> Scene {
    let particles = format!("domain.particles=[{nx},{ny}]");
    let spacing = format!("domain.spacing={spacing}");
    let mut o = vec![
        particles.as_str(),
        spacing.as_str(),
        "domain.boundary=[\"free_surface\",\"free_surface\"]",
        DEGENERATE,
    ];
    o.extend_from_slice(extra);
    scene(&o)
}

/// (L_M μ)_i at an edge and a corner particle, and one explicit step there, against Eq. 17
/// summed by hand from kernel gradients and positions with M_i = m0 c_i(1 − c_i).
#[test]
fn operator_at_an_edge_particle_matches_the_sum_by_hand() {
    let (nx, ny, h) = (10, 8, 0.5);
    let s = free_surface_scene(nx, ny, h, &[]);
    let hand = Hand::new(nx, ny, h);
    for (a, b) in hand.volume.iter().zip(&s.volume) {
        assert!((a - b).abs() < 1e-14, "Shepard volume {b}, by hand {a}");
    }
    let c: Vec<f64> = hand
        .x
        .iter()
        .map(|p| 0.3 + 0.2 * (0.7 * p[0] + 0.3).sin() * (0.4 * p[1]).cos())
        .collect();
    let mu: Vec<f64> = hand
        .x
        .iter()
        .map(|p| (1.3 * p[0]).cos() + 0.5 * p[1] * p[1])
        .collect();
    let m: Vec<f64> = c.iter().map(|c| c * (1.0 - c)).collect();
    let mut op = s
        .mobility_operator()
        .expect("a degenerate mobility has an operator");
    let law = s.mobility_law;
    op.refresh(&c, |c| law.at(c));
    let mut lm = vec![0.0; c.len()];
    op.apply(&mu, &mut lm);
    let edge = nx / 2; // bottom row, middle
    let corner = 0;
    for i in [edge, corner, nx * (ny / 2) + nx / 2] {
        let expected = hand.div_m_grad(i, &m, &mu);
        assert!(
            (lm[i] - expected).abs() < 1e-12 * expected.abs(),
            "particle {i}: operator {}, by hand {expected}",
            lm[i]
        );
    }
    // The edge value is not M(c_i) times the unit Laplacian: the pair average matters.
    let ones = vec![1.0; c.len()];
    let unit = hand.div_m_grad(edge, &ones, &mu);
    assert!((lm[edge] - m[edge] * unit).abs() > 1e-3 * lm[edge].abs());

    // One explicit step: Δc_i = Δt (L_M μ(c))_i with μ = f0'(c) − κ ∇²c, ∇²c also by hand.
    let (omega, kbt, kappa) = (1.0, 0.21, 2.0);
    let lap_c: Vec<f64> = (0..c.len())
        .map(|j| hand.div_m_grad(j, &ones, &c))
        .collect();
    let mu: Vec<f64> = c
        .iter()
        .zip(&lap_c)
        .map(|(&c, &l)| omega * (1.0 - 2.0 * c) + kbt * (c / (1.0 - c)).ln() - kappa * l)
        .collect();
    let dt = 1e-3;
    let mut stepped = c.clone();
    Explicit::new(&s, dt).step(&mut stepped, 1.0).unwrap();
    for i in [edge, corner] {
        let expected = hand.div_m_grad(i, &m, &mu);
        let got = (stepped[i] - c[i]) / dt;
        assert!(
            (got - expected).abs() < 1e-9 * expected.abs(),
            "explicit step at {i}: {got}, by hand {expected}"
        );
    }
}

fn relative_mass_drift(s: &Scene, c0: &[f64], c: &[f64]) -> f64 {
    let m0 = mass(s, c0);
    ((mass(s, c) - m0) / m0).abs()
}

/// Σ V_i (L_M μ)_i = 0 for any μ and c, and runs keep Σ V c to 1e-12 with both schemes.
#[test]
fn degenerate_mobility_conserves_mass_exactly() {
    let s = free_surface_scene(24, 20, 1.0, &[]);
    let mut op = s.mobility_operator().unwrap();
    let c: Vec<f64> = (0..s.len())
        .map(|i| 0.05 + 0.9 * ((i * 7919) % 1013) as f64 / 1013.0)
        .collect();
    let mu: Vec<f64> = (0..s.len())
        .map(|i| ((i * 104729) % 997) as f64 / 997.0 - 0.5)
        .collect();
    let law = s.mobility_law;
    op.refresh(&c, |c| law.at(c));
    let mut lm = vec![0.0; s.len()];
    op.apply(&mu, &mut lm);
    let total: f64 = lm.iter().zip(&s.volume).map(|(l, v)| l * v).sum();
    let size: f64 = lm.iter().zip(&s.volume).map(|(l, v)| (l * v).abs()).sum();
    assert!(total.abs() < 1e-13 * size, "Σ V L_M μ = {total} of {size}");

    // Explicit, periodic along x and free along y (Shepard volumes at the edges).
    let s = scene(&[
        "domain.particles=[40,40]",
        "domain.boundary=[\"periodic\",\"free_surface\"]",
        "initial.amplitude=0.05",
        DEGENERATE,
    ]);
    let c0 = s.initial_field().unwrap();
    let mut c = c0.clone();
    let mut lc = vec![0.0; c.len()];
    let mut e_prev = energy(&s, &c, &mut lc);
    let mut ex = Explicit::new(&s, 0.02);
    for _ in 0..5000 {
        ex.step(&mut c, f64::INFINITY).unwrap();
        let e = energy(&s, &c, &mut lc);
        assert!(e <= e_prev * (1.0 + 1e-12), "energy rose {e_prev} -> {e}");
        e_prev = e;
    }
    let drift = relative_mass_drift(&s, &c0, &c);
    assert!(drift < 1e-12, "explicit: relative mass drift {drift:e}");
    let spread = c.iter().fold(0.0f64, |m, &v| m.max((v - 0.4).abs()));
    assert!(
        spread > 0.06,
        "the field must evolve beyond its noise: {spread}"
    );

    // Semi-implicit, the default adaptive SBDF2, to the start of the separation.
    let s = scene(&["domain.particles=[48,48]", DEGENERATE]);
    let c0 = s.initial_field().unwrap();
    let mut c = c0.clone();
    let mut st = stepper(&s, &c).unwrap();
    while st.time() < 300.0 {
        st.step(&mut c, 300.0).unwrap();
    }
    let drift = relative_mass_drift(&s, &c0, &c);
    assert!(
        drift < 1e-12,
        "semi-implicit: relative mass drift {drift:e}"
    );
    let (lo, hi) = c
        .iter()
        .fold((1.0f64, 0.0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    assert!(hi - lo > 0.5, "not separating: c in [{lo}, {hi}]");
}

/// λ(k) of the interior stencil summed here: `Σ_j 2 V W'(r)/r (1 − cos k·x_j)`.
fn symbol(k: [f64; 2]) -> f64 {
    let mut l = 0.0;
    for dy in -4i32..=4 {
        for dx in -4i32..=4 {
            let r = ((dx * dx + dy * dy) as f64).sqrt();
            if r > 0.0 && r < 3.1 {
                l += 2.0 * dw_dr(r, 3.1) / r * (1.0 - (k[0] * dx as f64 + k[1] * dy as f64).cos());
            }
        }
    }
    l
}

/// A single mode about uniform c0 grows at σ(k) of the constant-mobility dispersion with
/// M = m0 c0(1 − c0): `σ = M λ(k) (f0''(c0) − κ λ(k))`, for the explicit and the semi-implicit
/// scheme (which treats M(c) − M_ref explicitly).
#[test]
fn single_mode_grows_at_the_rate_of_the_mobility_at_c0() {
    let (nx, ny, mode) = (35, 20, 3);
    let k = [2.0 * PI * mode as f64 / nx as f64, 0.0];
    for (c0, m0) in [(0.4, 1.0), (0.3, 2.0)] {
        let keys = [
            format!("domain.particles=[{nx},{ny}]"),
            "initial.amplitude=0.0".into(),
            format!("initial.c0={c0}"),
            format!("model.mobility={{ kind = \"degenerate\", m0 = {m0} }}"),
            "time.adaptive=false".into(),
            "time.order=2".into(),
            "time.dt=0.005".into(),
        ];
        let keys: Vec<&str> = keys.iter().map(String::as_str).collect();
        let s = scene(&keys);
        let l = symbol(k);
        let m = m0 * c0 * (1.0 - c0);
        let sigma = m * l * (s.free_energy.d2f(c0) - s.kappa * l);
        assert!(sigma > 0.0);
        let shape: Vec<f64> = s
            .positions
            .iter()
            .map(|p| (k[0] * (p[0] - 0.5)).cos())
            .collect();
        let eps = 1e-7;
        let amp = |c: &[f64]| c.iter().zip(&shape).map(|(c, m)| (c - c0) * m).sum::<f64>();
        let t = 6.0;
        let start: Vec<f64> = shape.iter().map(|m| c0 + eps * m).collect();
        let a0 = amp(&start);
        let mut ex = Explicit::new(&s, 0.001);
        let mut c = start.clone();
        while ex.time() < t - 1e-9 {
            ex.step(&mut c, f64::INFINITY).unwrap();
        }
        let rate = (amp(&c) / a0).ln() / t;
        assert!(
            (rate / sigma - 1.0).abs() < 0.01,
            "explicit, c0 {c0}: measured {rate}, predicted {sigma}"
        );
        let mut c = start.clone();
        let mut st = stepper(&s, &c).unwrap();
        while st.time() < t {
            st.step(&mut c, t).unwrap();
        }
        let rate = (amp(&c) / a0).ln() / t;
        assert!(
            (rate / sigma - 1.0).abs() < 0.01,
            "semi-implicit, c0 {c0}: measured {rate}, predicted {sigma}"
        );
    }
}

/// `sphch check` with a bad `model.mobility`: exit 2, the key named and what is valid; a good
/// one with convex splitting: exit 0.
#[test]
fn bad_mobility_keys_are_refused_with_the_key_named() {
    let cases: [(&str, &[&str]); 6] = [
        (
            "model.mobility={ kind = \"degen\", m0 = 1.0 }",
            &["model.mobility.kind", "\"degenerate\"", "\"constant\""],
        ),
        (
            "model.mobility={ kind = \"degenerate\" }",
            &["model.mobility.m0", "required"],
        ),
        (
            "model.mobility={ kind = \"degenerate\", m0 = -1.0 }",
            &["model.mobility.m0", "> 0"],
        ),
        (
            "model.mobility={ kind = \"degenerate\", m0 = 0 }",
            &["model.mobility.m0", "> 0"],
        ),
        (
            "model.mobility={ kind = \"degenerate\", m0 = 1.0, m1 = 2.0 }",
            &["model.mobility.m1", "kind, m0"],
        ),
        (
            "model.mobility={ m0 = 1.0 }",
            &["model.mobility.kind", "required"],
        ),
    ];
    for (set, needles) in cases {
        let r = sphch().args(["check", "--set", set]).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{set}: {err}");
        for n in needles {
            assert!(err.contains(n), "{set}: `{n}` missing from: {err}");
        }
    }
    let r = sphch()
        .args([
            "check",
            "--set",
            DEGENERATE,
            "--set",
            "time.scheme=convex_splitting",
        ])
        .output()
        .unwrap();
    // Convex splitting takes a degenerate mobility (tests/convex_splitting_mobility.rs).
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(0), "{err}");
    let r = sphch()
        .args(["check", "--set", DEGENERATE])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&r.stdout);
    assert_eq!(r.status.code(), Some(0));
    assert!(out.contains("M(0.4000) = 0.2400"), "{out}");
}
