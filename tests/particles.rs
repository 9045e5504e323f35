//! Particle sets other than the paper's lattice: perturbed lattices, rings in a disc, files of
//! positions. Checked against the continuum (growth rates), against exact conservation, and for
//! refusals of bad input.

mod common;
use common::{config, sphch};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::scene::Scene;
use std::f64::consts::PI;

const C0: f64 = 0.4;

/// The growth rate of the mode `shape` (a function of position) from a start of amplitude 1e-7,
/// by explicit Euler (Δt = 0.001) for time `t`: the ratio of the volume-weighted projections.
fn measured_rate(s: &Scene, shape: &dyn Fn(&[f64; 3]) -> f64, t: f64) -> f64 {
    let mode: Vec<f64> = s.positions.iter().map(shape).collect();
    let eps = 1e-7;
    let mut c: Vec<f64> = mode.iter().map(|m| C0 + eps * m).collect();
    let amp = |c: &[f64]| {
        c.iter()
            .zip(&mode)
            .zip(&s.volume)
            .map(|((c, m), v)| (c - C0) * m * v)
            .sum::<f64>()
    };
    let a0 = amp(&c);
    let mut ex = Explicit::new(s, 0.001);
    while ex.time() < t - 1e-9 {
        ex.step(&mut c, f64::INFINITY).unwrap();
    }
    (amp(&c) / a0).ln() / t
}

/// σ(k) = −M k² (f0''(c0) + κ k²), the continuum's rate.
fn continuum(s: &Scene, k: f64) -> f64 {
    -s.mobility * k * k * (s.free_energy.d2f(C0) + s.kappa * k * k)
}

fn perturbed(extra: &[&str]) -> Scene {
    let mut keys = vec![
        "domain.particles=[50,50]",
        "domain.arrangement=\"perturbed\"",
        "domain.amplitude=0.2",
        "initial.amplitude=0.0",
    ];
    keys.extend_from_slice(extra);
    Scene::build(config(&keys)).unwrap()
}

/// A mode of wavelength 25 spacings on 20 %-perturbed periodic particles: Brookshaw's operator
/// is off the continuum by more than 3 % on one of two seeds; the corrected one is within 1.5 %
/// on both.
#[test]
fn a_mode_on_perturbed_particles_grows_at_the_continuum_rate() {
    let k = 2.0 * PI / 25.0;
    let shape = |x: &[f64; 3]| (k * x[0]).cos();
    let mut errors = vec![];
    for laplacian in ["brookshaw", "corrected"] {
        let key = format!("kernel.laplacian=\"{laplacian}\"");
        let mut worst: f64 = 0.0;
        for seed in ["domain.seed=1", "domain.seed=2"] {
            let s = perturbed(&[&key, seed]);
            let sigma = continuum(&s, k);
            let rel = measured_rate(&s, &shape, 5.0) / sigma - 1.0;
            eprintln!("{laplacian} {seed}: rate / continuum − 1 = {rel:.4}");
            worst = worst.max(rel.abs());
        }
        errors.push(worst);
    }
    // Measured: Brookshaw −2.8 % and −3.5 %, corrected −0.8 % and −1.1 % (seeds 1, 2).
    assert!(errors[0] > 0.03, "Brookshaw's rate is off by {}", errors[0]);
    assert!(
        errors[1] < 0.015,
        "the corrected rate is off by {}",
        errors[1]
    );
    assert!(errors[0] > 2.5 * errors[1], "{errors:?}");
}

/// Mass Σ m_i c_i is kept to 1e-12 on disordered particles and in a disc, by every scheme.
#[test]
fn every_scheme_keeps_mass_on_disordered_particles() {
    let dir = tempfile::tempdir().unwrap();
    let sets: [&[&str]; 2] = [
        &[
            "domain.particles=[30,30]",
            "domain.arrangement=\"perturbed\"",
            "domain.amplitude=0.3",
        ],
        &[
            "domain.particles=[30,30]",
            "domain.boundary=[\"free_surface\",\"free_surface\"]",
            "domain.shape=\"disc\"",
            "domain.radius=14.0",
            "kernel.laplacian=\"corrected\"",
        ],
    ];
    let schemes: [&[&str]; 5] = [
        &["time.scheme=\"explicit\"", "time.dt=0.005", "time.t_end=10"],
        &[
            "time.scheme=\"semi_implicit\"",
            "time.order=1",
            "time.t_end=30",
        ],
        &["time.t_end=30"],
        &["time.scheme=\"convex_splitting\"", "time.t_end=30"],
        &[
            "time.t_end=30",
            "model.mobility={kind=\"degenerate\",m0=1.0}",
        ],
    ];
    for (k, set) in sets.iter().enumerate() {
        for (j, scheme) in schemes.iter().enumerate() {
            let out = dir.path().join(format!("run{k}{j}"));
            let mut cmd = sphch();
            cmd.arg("run").arg("--out").arg(&out);
            for key in set.iter().chain(scheme.iter()).chain(&["output.every=10"]) {
                cmd.arg("--set").arg(key);
            }
            let o = cmd.output().unwrap();
            assert!(
                o.status.success(),
                "{set:?} {scheme:?}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
            let mass: Vec<f64> = ts
                .lines()
                .skip(1)
                .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
                .collect();
            let drift = (mass.last().unwrap() / mass[0] - 1.0).abs();
            assert!(drift < 1e-12, "{set:?} {scheme:?}: mass drifts by {drift}");
            assert!(mass.len() >= 2);
        }
    }
}

/// The ternary model on a perturbed set keeps both masses.
#[test]
fn the_ternary_model_keeps_both_masses_on_disordered_particles() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("t.toml");
    std::fs::write(&scene, sphch::config::TERNARY_SCENE).unwrap();
    let out = dir.path().join("run");
    let o = sphch()
        .arg("run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .args(["--set", "domain.particles=[30,30]"])
        .args(["--set", "domain.arrangement=\"perturbed\""])
        .args(["--set", "domain.amplitude=0.25"])
        .args(["--set", "kernel.laplacian=\"corrected\""])
        .args(["--set", "time.t_end=20", "--set", "output.every=10"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let rows: Vec<Vec<f64>> = ts
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    for col in [4, 5] {
        let drift = (rows.last().unwrap()[col] / rows[0][col] - 1.0).abs();
        assert!(drift < 1e-12, "column {col}: mass drifts by {drift}");
    }
}

/// Bad positions files and solvers that need the lattice: exit 2, naming the line or the key,
/// nothing written.
#[test]
fn bad_particle_input_exits_2_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let positions = dir.path().join("p.csv");
    let run = |text: &str, extra: &[&str]| {
        std::fs::write(&positions, text).unwrap();
        let out = dir.path().join("never");
        let mut cmd = sphch();
        cmd.arg("run").arg("--out").arg(&out);
        for key in [
            "domain.particles=[4,4]".to_string(),
            "domain.boundary=[\"free_surface\",\"free_surface\"]".to_string(),
            "domain.arrangement=\"file\"".to_string(),
            format!("domain.path=\"{}\"", positions.display()),
        ]
        .iter()
        .map(String::as_str)
        .chain(extra.iter().copied())
        {
            cmd.arg("--set").arg(key);
        }
        let o = cmd.output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!out.exists(), "nothing is written");
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    assert!(run("x,y\n0.5,nan\n", &[]).contains("p.csv, line 2: `nan` is not a finite number"));
    assert!(run("x,y\n0.5,0.5\n1.5,0.5\n0.5,0.5\n", &[]).contains("line 4"));
    assert!(run("x,y\n0.5,0.5\n9,0.5\n", &[])
        .contains("line 3: the point (9, 0.5) lies outside the box"));
    assert!(run("x\n0.5\n", &[]).contains("line 1: header is `x`"));
    let mut grid = String::from("x,y\n");
    for i in 0..16 {
        grid.push_str(&format!(
            "{},{}\n",
            0.5 + (i % 4) as f64,
            0.5 + (i / 4) as f64
        ));
    }
    assert!(
        run(&grid, &["solver.kind=\"fft\""]).contains("need the particles on the box's lattice")
    );
    assert!(run(&grid, &["domain.amplitude=0.1"]).contains("key `domain.amplitude` belongs to"));
}

/// J0 by its power series (enough terms for x ≤ 4 to round-off).
fn bessel_j0(x: f64) -> f64 {
    let (mut term, mut sum) = (1.0, 1.0);
    for m in 1..40 {
        term *= -(x * x / 4.0) / (m * m) as f64;
        sum += term;
    }
    sum
}

/// The first radial mode of a disc with no flux across its edge, J0(α r) with α = 3.8317/R
/// (J0'(αR) = 0), grows at the continuum's rate within 3 % on the ring-filled disc.
#[test]
fn a_bessel_mode_on_a_disc_grows_at_the_continuum_rate() {
    let radius = 20.0;
    let s = Scene::build(config(&[
        "domain.particles=[44,44]",
        "domain.boundary=[\"free_surface\",\"free_surface\"]",
        "domain.shape=\"disc\"",
        "domain.radius=20.0",
        "kernel.laplacian=\"corrected\"",
        "initial.amplitude=0.0",
    ]))
    .unwrap();
    let alpha = 3.831_705_970_207_512 / radius;
    let shape =
        |x: &[f64; 3]| bessel_j0(alpha * ((x[0] - 22.0).powi(2) + (x[1] - 22.0).powi(2)).sqrt());
    let sigma = continuum(&s, alpha);
    let rel = measured_rate(&s, &shape, 5.0) / sigma - 1.0;
    eprintln!("disc, corrected: rate / continuum − 1 = {rel:.4}");
    assert!(rel.abs() < 0.03, "rate off the continuum by {rel}");
}

/// The keys of a set or a shape, misplaced or out of range, are refused naming the key.
#[test]
fn misplaced_or_out_of_range_particle_keys_are_refused() {
    let err = |keys: &[&str]| {
        let o: Vec<String> = keys.iter().map(|s| s.to_string()).collect();
        sphch::config::parse(sphch::config::VALIDATION_SCENE, "v", &o)
            .unwrap_err()
            .to_string()
    };
    let free = "domain.boundary=[\"free_surface\",\"free_surface\"]";
    assert!(
        err(&["domain.arrangement=\"perturbed\""]).contains("key `domain.amplitude` is required")
    );
    assert!(
        err(&["domain.arrangement=\"perturbed\"", "domain.amplitude=0.5"]).contains("[0, 0.5)")
    );
    assert!(err(&["domain.seed=3"]).contains("key `domain.seed` belongs to"));
    assert!(err(&["domain.arrangement=\"file\""]).contains("key `domain.path` is required"));
    assert!(err(&["domain.shape=\"disc\"", "domain.radius=20.0"]).contains("key `domain.boundary`"));
    assert!(err(&["domain.shape=\"disc\"", free]).contains("key `domain.radius` is required"));
    assert!(err(&["domain.shape=\"disc\"", free, "domain.radius=60.0"]).contains("does not fit"));
    assert!(
        err(&["domain.shape=\"disc\"", free, "domain.radius=1.5"]).contains("at least 2 spacings")
    );
    assert!(err(&[
        "domain.shape=\"annulus\"",
        free,
        "domain.inner_radius=10.0",
        "domain.outer_radius=11.0"
    ])
    .contains("annulus must be at least 2 spacings wide"));
    assert!(err(&["domain.radius=5.0"]).contains("belongs to `domain.shape = \"disc\"`"));
    assert!(err(&[
        "initial.kind=\"rings\"",
        "initial.rings=[{r_max=10.0,c0=0.3},{r_max=5.0,c0=0.4},{c0=0.4}]"
    ])
    .contains("initial.rings[1].r_max"));
    assert!(err(&[
        "initial.kind=\"rings\"",
        "initial.rings=[{r_max=10.0,c0=0.3}]"
    ])
    .contains("the last region reaches the edge"));
}

/// A ring of the rich phase at off-equilibrium compositions in an annulus, with noise, relaxes
/// to a radially symmetric state: at t = 200 the spread of c around each circle is small beside
/// the contrast between the ring and the rest, and the ring's middle has moved towards the
/// binodal.
#[test]
fn an_off_equilibrium_ring_in_an_annulus_relaxes_radially() {
    let s = Scene::build(config(&[
        "domain.particles=[52,52]",
        "domain.boundary=[\"free_surface\",\"free_surface\"]",
        "domain.shape=\"annulus\"",
        "domain.inner_radius=8.0",
        "domain.outer_radius=25.0",
        "kernel.laplacian=\"corrected\"",
        "initial.kind=\"rings\"",
        "initial.rings=[{r_max=14.0,c0=0.2},{r_max=19.0,c0=0.75},{c0=0.2}]",
        "initial.amplitude=0.02",
    ]))
    .unwrap();
    let mut c = s.initial_field().unwrap();
    let m0 = sphch::diagnostics::mass(&s, &c);
    let mut st = sphch::run::stepper(&s, &c).unwrap();
    while st.time() < 200.0 {
        st.step(&mut c, 200.0).unwrap();
    }
    let m1 = sphch::diagnostics::mass(&s, &c);
    assert!(((m1 - m0) / m0).abs() < 1e-12, "mass {m0} -> {m1}");
    // Mean and spread of c on each ring of particles (they sit on circles of radius k + 8.5).
    let radius = |x: &[f64; 3]| ((x[0] - 26.0).powi(2) + (x[1] - 26.0).powi(2)).sqrt();
    let mut rings = vec![(0.0, 0.0, 0usize); 17];
    for (x, &ci) in s.positions.iter().zip(&c) {
        let k = (radius(x) - 8.0).floor() as usize;
        rings[k].0 += ci;
        rings[k].1 += ci * ci;
        rings[k].2 += 1;
    }
    let stats: Vec<(f64, f64)> = rings
        .iter()
        .map(|&(s1, s2, n)| {
            let mean = s1 / n as f64;
            (mean, (s2 / n as f64 - mean * mean).max(0.0).sqrt())
        })
        .collect();
    let means: Vec<f64> = stats.iter().map(|m| m.0).collect();
    let contrast = means.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - means.iter().cloned().fold(f64::INFINITY, f64::min);
    let spread = stats.iter().map(|m| m.1).fold(0.0, f64::max);
    assert!(contrast > 0.8, "ring contrast {contrast}: {means:?}");
    assert!(
        spread < 0.02 * contrast,
        "spread {spread} around a circle against contrast {contrast}"
    );
    // Measured 0.879 (from 0.75) at t = 200.
    let ring = means[8];
    assert!(
        ring > 0.85,
        "the ring's composition {ring} moved towards the binodal 0.99"
    );
}
