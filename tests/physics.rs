//! The discretisation against independent predictions: linear growth rates from the operator's
//! symbol, conservation of mass, decay of the free energy, the spinodal length scale.

mod common;
use common::scene;
use sphch::analysis::structure::structure_factor;
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::kernel::{Kernel, QuinticSpline};
use sphch::scene::Scene;
use std::f64::consts::PI;

/// The uniform composition the single modes grow or decay around.
const C0: f64 = 0.4;

/// λ(k) summed over the lattice stencil here, independently of the library's assembly.
fn symbol(kernel: &QuinticSpline, k: [f64; 2]) -> f64 {
    let reach = kernel.support_radius().ceil() as i32;
    let mut l = 0.0;
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            let r = ((dx * dx + dy * dy) as f64).sqrt();
            if r > 0.0 && r < kernel.support_radius() {
                l +=
                    2.0 * kernel.dw_dr(r) / r * (1.0 - (k[0] * dx as f64 + k[1] * dy as f64).cos());
            }
        }
    }
    l
}

/// Measured exponential growth rate of a single mode `m` along x (or the (m, m) diagonal) on an
/// nx × ny periodic lattice, explicit Euler for time `t`, and the predicted rate
/// `σ(k) = M λ(k) (f0''(c0) − κ λ(k))` with M, κ and f0'' of the scene that ran.
fn measured_rate(
    kernel: &QuinticSpline,
    keys: &[&str],
    nx: usize,
    ny: usize,
    m: usize,
    diagonal: bool,
    t: f64,
) -> (f64, f64, [f64; 2]) {
    let size = format!("domain.particles=[{nx},{ny}]");
    let mut overrides = vec![size.as_str(), "initial.amplitude=0.0"];
    overrides.extend_from_slice(keys);
    let s = scene(&overrides);
    let k = [
        2.0 * PI * m as f64 / nx as f64,
        if diagonal {
            2.0 * PI * m as f64 / ny as f64
        } else {
            0.0
        },
    ];
    let eps = 1e-7;
    // Phase chosen so the grid-scale mode k = π does not vanish on particles at (i + ½).
    let mode: Vec<f64> = s
        .positions
        .iter()
        .map(|p| (k[0] * (p[0] - 0.5) + k[1] * (p[1] - 0.5)).cos())
        .collect();
    let mut c: Vec<f64> = mode.iter().map(|m| C0 + eps * m).collect();
    let amp = |c: &[f64]| c.iter().zip(&mode).map(|(c, m)| (c - C0) * m).sum::<f64>();
    let a0 = amp(&c);
    let dt = 0.001;
    let mut ex = Explicit::new(&s, dt);
    while ex.time() < t - 1e-9 {
        ex.step(&mut c, f64::INFINITY).unwrap();
    }
    ((amp(&c) / a0).ln() / t, predicted(&s, kernel, k), k)
}

/// Linear theory on the lattice: the symbol is summed here from `kernel` (built by the test from
/// the key's meaning), the constants are the scene's.
fn predicted(s: &Scene, kernel: &QuinticSpline, k: [f64; 2]) -> f64 {
    let l = symbol(kernel, k);
    s.mobility * l * (s.free_energy.d2f(C0) - s.kappa * l)
}

#[test]
fn fastest_and_band_edge_modes_grow_at_the_discrete_rate() {
    let kern = QuinticSpline::with_support(3.1, 2);
    // Wavelength 35/3 = 11.67 ≈ the fastest 11.63, and 41/5 = 8.2 near the band edge 8.06.
    for (nx, m) in [(35, 3), (41, 5)] {
        let (rate, sigma, _) =
            measured_rate(&kern, &["kernel.support_radius=3.1"], nx, 20, m, false, 4.0);
        assert!(sigma > 0.0);
        assert!(
            (rate / sigma - 1.0).abs() < 0.01,
            "nx {nx} m {m}: measured {rate}, predicted {sigma}"
        );
    }
    // Other constants, other rates: M, κ and f0'' (through ω, kBT) all enter the prediction.
    let keys = [
        "kernel.support_radius=3.1",
        "model.mobility=0.5",
        "model.kappa=1.5",
        "model.omega=1.2",
        "model.kbt=0.25",
    ];
    let (rate, sigma, _) = measured_rate(&kern, &keys, 35, 20, 3, false, 4.0);
    assert!(
        sigma > 0.0 && (rate / sigma - 1.0).abs() < 0.01,
        "other constants: measured {rate}, predicted {sigma}"
    );
    // A decaying mode decays at the predicted rate too.
    let (rate, sigma, _) =
        measured_rate(&kern, &["kernel.support_radius=3.1"], 24, 24, 6, true, 1.0);
    assert!(
        sigma < 0.0 && (rate / sigma - 1.0).abs() < 0.01,
        "measured {rate}, predicted {sigma}"
    );
}

#[test]
fn wide_kernel_grows_a_grid_scale_mode() {
    let kern = QuinticSpline::new(3.1, 2);
    let (rate, sigma, k) = measured_rate(
        &kern,
        &["kernel.smoothing_length=3.1"],
        20,
        20,
        10,
        false,
        4.0,
    );
    assert_eq!(k[0], PI);
    // Continuum theory: σ = k²(−f0'' − κk²) < 0 at k = π; the discrete operator says it grows.
    assert!(sigma > 0.1, "{sigma}");
    assert!(
        (rate / sigma - 1.0).abs() < 0.01,
        "measured {rate}, predicted {sigma}"
    );
}

#[test]
fn explicit_conserves_mass_and_decreases_energy() {
    let s = scene(&["domain.particles=[40,40]", "initial.amplitude=0.05"]);
    let mut c = s.initial_field().unwrap();
    let mut lc = vec![0.0; c.len()];
    let m0 = mass(&s, &c);
    let mut e_prev = energy(&s, &c, &mut lc);
    let mut ex = Explicit::new(&s, 0.001);
    for _ in 0..1000 {
        ex.step(&mut c, f64::INFINITY).unwrap();
        let e = energy(&s, &c, &mut lc);
        assert!(
            e <= e_prev * (1.0 + 1e-12),
            "energy rose from {e_prev} to {e} at step {}",
            ex.steps()
        );
        e_prev = e;
    }
    let m = mass(&s, &c);
    assert!(((m - m0) / m0).abs() < 1e-12, "mass {m0} -> {m}");
    assert!(
        e_prev < energy(&s, &s.initial_field().unwrap(), &mut lc),
        "energy decreased overall"
    );
}

#[test]
fn spinodal_wavelength_at_t50_matches_the_discrete_fastest_mode() {
    let s = scene(&[]);
    let mut c = s.initial_field().unwrap();
    let mean = c.iter().sum::<f64>() / c.len() as f64;
    assert!(
        (mean - C0).abs() < 1e-3,
        "the scene's initial field averages {mean}"
    );
    // The fastest-growing wavelength of σ(k) along x, with the scene's constants.
    let kern = QuinticSpline::with_support(3.1, 2);
    let fastest = (1..=2000)
        .map(|i| PI * i as f64 / 2000.0)
        .max_by(|a, b| {
            let sa = predicted(&s, &kern, [*a, 0.0]);
            let sb = predicted(&s, &kern, [*b, 0.0]);
            sa.partial_cmp(&sb).unwrap()
        })
        .map(|k| 2.0 * PI / k)
        .unwrap();
    assert!(
        (fastest / 11.6 - 1.0).abs() < 0.02,
        "fastest wavelength {fastest} (DESIGN.md: about 11.6)"
    );
    let mut ex = Explicit::new(&s, 0.001);
    while ex.time() < 50.0 - 1e-9 {
        ex.step(&mut c, f64::INFINITY).unwrap();
    }
    let sf = structure_factor(&c, &[100, 100], 1.0);
    assert!(
        (sf.length_peak / fastest - 1.0).abs() < 0.1,
        "peak length {}, fastest mode {fastest}",
        sf.length_peak
    );
}
