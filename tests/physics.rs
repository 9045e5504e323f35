//! The discretisation against independent predictions: linear growth rates from the operator's
//! symbol, conservation of mass, decay of the free energy, the spinodal length scale.

mod common;
use common::scene;
use sphch::analysis::structure::structure_factor;
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::kernel::{Kernel, QuinticSpline};
use std::f64::consts::PI;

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
/// nx × ny periodic lattice, explicit Euler for time `t`.
fn measured_rate(
    kernel_key: &str,
    nx: usize,
    ny: usize,
    m: usize,
    diagonal: bool,
    t: f64,
) -> (f64, [f64; 2]) {
    let s = scene(&[
        &format!("domain.particles=[{nx},{ny}]"),
        kernel_key,
        "initial.amplitude=0.0",
    ]);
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
    let mut c: Vec<f64> = mode.iter().map(|m| 0.4 + eps * m).collect();
    let amp = |c: &[f64]| c.iter().zip(&mode).map(|(c, m)| (c - 0.4) * m).sum::<f64>();
    let a0 = amp(&c);
    let dt = 0.001;
    let mut ex = Explicit::new(&s, dt);
    while ex.time() < t - 1e-9 {
        ex.step(&mut c, f64::INFINITY).unwrap();
    }
    ((amp(&c) / a0).ln() / t, k)
}

fn predicted(kernel: &QuinticSpline, k: [f64; 2]) -> f64 {
    let l = symbol(kernel, k);
    let f2 = -2.0 + 0.21 / (0.4 * 0.6);
    l * (f2 - 2.0 * l)
}

#[test]
fn fastest_and_band_edge_modes_grow_at_the_discrete_rate() {
    let kern = QuinticSpline::with_support(3.1, 2);
    // Wavelength 35/3 = 11.67 ≈ the fastest 11.63, and 41/5 = 8.2 near the band edge 8.06.
    for (nx, m) in [(35, 3), (41, 5)] {
        let (rate, k) = measured_rate("kernel.support_radius=3.1", nx, 20, m, false, 4.0);
        let sigma = predicted(&kern, k);
        assert!(sigma > 0.0);
        assert!(
            (rate / sigma - 1.0).abs() < 0.01,
            "nx {nx} m {m}: measured {rate}, predicted {sigma}"
        );
    }
    // A decaying mode decays at the predicted rate too.
    let (rate, k) = measured_rate("kernel.support_radius=3.1", 24, 24, 6, true, 1.0);
    let sigma = predicted(&kern, k);
    assert!(
        sigma < 0.0 && (rate / sigma - 1.0).abs() < 0.01,
        "measured {rate}, predicted {sigma}"
    );
}

#[test]
fn wide_kernel_grows_a_grid_scale_mode() {
    let kern = QuinticSpline::new(3.1, 2);
    let (rate, k) = measured_rate("kernel.smoothing_length=3.1", 20, 20, 10, false, 4.0);
    assert_eq!(k[0], PI);
    let sigma = predicted(&kern, k);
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
    let mut ex = Explicit::new(&s, 0.001);
    while ex.time() < 50.0 - 1e-9 {
        ex.step(&mut c, f64::INFINITY).unwrap();
    }
    let sf = structure_factor(&c, 100, 100, 1.0);
    assert!(
        (sf.length_peak / 11.6 - 1.0).abs() < 0.1,
        "peak length {}",
        sf.length_peak
    );
}
