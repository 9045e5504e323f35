//! Free surfaces (paper §2.3): the Shepard-renormalised volumes, the operator at an edge and a
//! corner against a hand computation, and what the dynamics must keep: mass, a uniform state,
//! the decay of the free energy, no flux through the surface.

mod common;
use common::scene;
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::operators::summation_density;
use sphch::run::stepper;
use sphch::scene::Scene;

const STRIP: &str = "domain.boundary=[\"periodic\",\"free_surface\"]";
const BOX: &str = "domain.boundary=[\"free_surface\",\"free_surface\"]";

/// dW/dr of the 2D quintic spline with support 3h, written out here from Morris et al. (1997).
fn quintic_dw(r: f64, support: f64) -> f64 {
    let h = support / 3.0;
    let q = r / h;
    let p = |x: f64| if x > 0.0 { x.powi(4) } else { 0.0 };
    let sigma = 7.0 / (478.0 * std::f64::consts::PI * h * h);
    -5.0 * sigma / h * (p(3.0 - q) - 6.0 * p(2.0 - q) + 15.0 * p(1.0 - q))
}

/// `(L A)_i = Σ_j 2 V_j W'(r)/r (A_i − A_j)` over the lattice points inside the box, by hand.
fn by_hand(s: &Scene, i: usize, a: impl Fn(f64, f64) -> f64) -> f64 {
    let support = s.kernel.support_radius();
    let [nx, ny] = [s.lattice.counts[0], s.lattice.counts[1]];
    let pi = s.positions[i];
    let mut sum = 0.0;
    for jy in 0..ny {
        for jx in 0..nx {
            let (x, y) = (jx as f64 + 0.5, jy as f64 + 0.5);
            let r = ((x - pi[0]).powi(2) + (y - pi[1]).powi(2)).sqrt();
            if r > 0.0 && r < support {
                sum += 2.0 * quintic_dw(r, support) / r * (a(pi[0], pi[1]) - a(x, y));
            }
        }
    }
    sum
}

#[test]
fn operator_at_an_edge_and_a_corner_matches_a_hand_computation() {
    let s = scene(&["domain.particles=[12,12]", BOX, "solver.kind=\"direct\""]);
    let field = |x: f64, y: f64| x * x + 3.0 * y - 0.1 * x * y;
    let a: Vec<f64> = s.positions.iter().map(|p| field(p[0], p[1])).collect();
    let mut la = vec![0.0; a.len()];
    s.laplacian.apply(&a, &mut la);
    let corner = 0;
    let edge = 5; // (5.5, 0.5) on the bottom surface
    let interior = 5 + 12 * 5;
    for i in [corner, edge, interior] {
        let expected = by_hand(&s, i, field);
        assert!(
            (la[i] - expected).abs() < 1e-12 * expected.abs().max(1.0),
            "particle {i}: operator {} against hand {expected}",
            la[i]
        );
    }
    // Shepard keeps the volumes at exactly one spacing² even at the corner, where plain
    // summation (Eq. 8) misses the part of the kernel outside the box (measured: 0.77 at an
    // edge, 0.59 at a corner, the first particles sitting half a spacing inside).
    assert!(s.volume.iter().all(|&v| (v - 1.0).abs() < 1e-12));
    let rho = summation_density(&s.neighbor_list(), &*s.kernel, &vec![1.0; s.len()]);
    assert!(
        rho[corner] < 0.62
            && rho[edge] < 0.8
            && rho[corner] < rho[edge]
            && (rho[interior] - 1.0).abs() < 0.01,
        "summation density corner {} edge {} interior {}",
        rho[corner],
        rho[edge],
        rho[interior]
    );
}

#[test]
fn no_flux_leaves_through_a_free_surface() {
    // μ = y² has a normal gradient 2y at the surfaces, so a continuum Laplacian integrates to the
    // flux ∮ ∂μ/∂n ≠ 0; the SPH operator at a free surface has no boundary term and sums to zero.
    for b in [STRIP, BOX] {
        let s = scene(&["domain.particles=[30,30]", b, "solver.kind=\"direct\""]);
        let mu: Vec<f64> = s.positions.iter().map(|p| p[1] * p[1]).collect();
        let mut lmu = vec![0.0; mu.len()];
        s.laplacian.apply(&mu, &mut lmu);
        let total: f64 = lmu.iter().zip(&s.volume).map(|(l, v)| l * v).sum();
        let size: f64 = lmu.iter().zip(&s.volume).map(|(l, v)| (l * v).abs()).sum();
        assert!(
            total.abs() < 1e-12 * size,
            "{b}: Σ V L μ = {total}, Σ |V L μ| = {size}"
        );
        // Inside, the operator is the Laplacian: ∇² y² = 2 within the kernel's consistency.
        let mid = 15 + 30 * 15;
        assert!(
            (lmu[mid] - 2.0).abs() < 0.05,
            "{b}: interior L y² = {}",
            lmu[mid]
        );
    }
}

/// Advance `steps` steps (or to `t_end`) and return the masses and energies seen after each.
fn evolve(
    s: &Scene,
    stepper: &mut dyn TimeStepper,
    c: &mut [f64],
    t_end: f64,
) -> (Vec<f64>, Vec<f64>) {
    let mut lc = vec![0.0; c.len()];
    let (mut masses, mut energies) = (vec![mass(s, c)], vec![energy(s, c, &mut lc)]);
    while stepper.time() < t_end {
        stepper.step(c, t_end).expect("step succeeds");
        masses.push(mass(s, c));
        energies.push(energy(s, c, &mut lc));
    }
    (masses, energies)
}

#[test]
fn mass_is_conserved_and_energy_decays_with_free_surfaces() {
    for b in [STRIP, BOX] {
        let s = scene(&[
            "domain.particles=[40,40]",
            b,
            "initial.amplitude=0.05",
            "time.t_end=60.0",
            "output.vtk_times=[0.0]",
        ]);
        let mut c = s.initial_field().unwrap();
        let mut stepper = stepper(&s, &c).unwrap();
        let (m, e) = evolve(&s, &mut *stepper, &mut c, 60.0);
        let drift = m.iter().map(|v| (v - m[0]).abs()).fold(0.0, f64::max) / m[0];
        assert!(drift < 1e-12, "{b}: mass drift {drift:e}");
        let rises = e.windows(2).filter(|w| w[1] > w[0] * (1.0 + 1e-12)).count();
        assert_eq!(
            rises,
            0,
            "{b}: energy rose in {rises} of {} steps",
            e.len() - 1
        );
        assert!(
            e.last().unwrap() < &(0.9 * e[0]),
            "{b}: the mixture did not decompose (E {} → {})",
            e[0],
            e.last().unwrap()
        );
        // The explicit scheme conserves mass on the same operator too.
        let mut c = s.initial_field().unwrap();
        let mut ex = Explicit::new(&s, 0.01);
        let (m, _) = evolve(&s, &mut ex, &mut c, 2.0);
        let drift = m.iter().map(|v| (v - m[0]).abs()).fold(0.0, f64::max) / m[0];
        assert!(drift < 1e-12, "{b}: explicit mass drift {drift:e}");
    }
}

#[test]
fn a_uniform_field_stays_uniform_up_to_the_surface() {
    // Outside the spinodal (c0 = 0.05) the uniform state is stable: it must stay exactly so.
    // Inside (c0 = 0.4) it is unstable and round-off grows at the linear rate (0.063 per unit
    // time), so there it is followed only for a short time.
    for b in [STRIP, BOX] {
        for (c0, t_end, limit) in [(0.05, 1000.0, 1e-13), (0.4, 20.0, 1e-12)] {
            let s = scene(&[
                "domain.particles=[30,30]",
                b,
                "initial.amplitude=0.0",
                &format!("initial.c0={c0}"),
            ]);
            let mut c = s.initial_field().unwrap();
            let mut stepper = stepper(&s, &c).unwrap();
            evolve(&s, &mut *stepper, &mut c, t_end);
            let off = c.iter().map(|v| (v - c0).abs()).fold(0.0, f64::max);
            assert!(off < limit, "{b}, c0 = {c0}: c moved by {off:e}");
            let mut c = s.initial_field().unwrap();
            let mut ex = Explicit::new(&s, 0.01);
            evolve(&s, &mut ex, &mut c, 1.0);
            let off = c.iter().map(|v| (v - c0).abs()).fold(0.0, f64::max);
            assert!(
                off < 1e-14,
                "{b}, c0 = {c0}: explicit steps moved c by {off:e}"
            );
        }
    }
}

#[test]
fn membrane_layers_put_polymer_solution_below_and_non_solvent_above() {
    let cfg = sphch::config::load(
        Some(std::path::Path::new("configs/membrane.toml")),
        &[
            "domain.particles=[40,60]".into(),
            "initial.layers=[{ y_max = 30.0, c0 = 0.4 }, { c0 = 0.01 }]".into(),
        ],
    )
    .unwrap();
    let s = Scene::build(cfg.scene).unwrap();
    let c = s.initial_field().unwrap();
    for (p, &v) in s.positions.iter().zip(&c) {
        let c0 = if p[1] < 30.0 { 0.4 } else { 0.01 };
        assert!((v - c0).abs() <= 5e-4, "c = {v} at y = {}", p[1]);
    }
    assert_eq!(s.config.solver.kind, sphch::config::SolverKind::Auto);
}

#[test]
fn figures_of_a_layered_run_show_the_top_layer() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    let status = common::sphch()
        .args(["run", "configs/membrane.toml", "-q", "--out"])
        .arg(&out)
        .args([
            "--set",
            "domain.particles=[40,60]",
            "--set",
            "initial.layers=[{ y_max = 30.0, c0 = 0.4 }, { c0 = 0.01 }]",
            "--set",
            "time.t_end=60.0",
            "--set",
            "output.vtk_times=[0.0, 60.0]",
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let status = common::sphch().arg("figures").arg(&out).status().unwrap();
    assert!(status.success());
    assert!(out.join("profile.png").exists() && out.join("series.png").exists());
    let layers = std::fs::read_to_string(out.join("layers.csv")).unwrap();
    let rows: Vec<Vec<&str>> = layers.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows[0], ["t", "y_top_layer", "row_mean", "row_min"]);
    // At t = 60 a polymer-rich layer has formed just below the initial interface at y = 30.
    let last = &rows[2];
    let y: f64 = last[1].parse().unwrap();
    let mean: f64 = last[2].parse().unwrap();
    assert!(y > 20.0 && y < 30.0 && mean > 0.5, "top layer {last:?}");
}
