//! Criterion benchmarks of the kernels behind `sphch bench`: the Laplacian product, each linear
//! solver's factorisation and solve, and one step of each scheme, on the validation scene
//! (100×100, fully periodic) and the membrane scene (150×300, periodic x, free surfaces y).
//!
//! `cargo bench` runs them all; `cargo bench -- laplacian` a group; `cargo bench -- --test` each
//! once. The end-to-end table a user runs on their own machine stays `sphch bench`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use sphch::commands::bench::scene_from;
use sphch::config::{MEMBRANE_SCENE, VALIDATION_SCENE};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::linsolve::{
    fft::FftSolver,
    fourier_banded::FourierBanded,
    sparse::{Cg, Direct},
    LinearSolver,
};
use sphch::run::stepper;
use sphch::scene::Scene;
use std::hint::black_box;

fn scene(text: &str, overrides: &[&str]) -> Scene {
    scene_from(text, overrides).expect("bench scene builds")
}

/// A deterministic, non-smooth vector (the same as `sphch bench` uses).
fn pseudo_random(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| ((i * 7919) % 1013) as f64 / 1013.0)
        .collect()
}

/// Implicit-system coefficients `(a, b)` of `I − a L + b L²` for dt = 0.1 with the validation
/// parameters (S = 27.5, κ = 2); `k` perturbs `a` so that no cached factorisation is reused.
fn coefficients(k: u64) -> (f64, f64) {
    (0.1 * 27.5 * (1.0 + 1e-3 * k as f64), 0.1 * 2.0)
}

fn laplacian(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("laplacian 100x100");
    for (label, key) in [
        ("support 3.1", "kernel.support_radius=3.1"),
        ("support 9.3", "kernel.smoothing_length=3.1"),
    ] {
        let s = scene(VALIDATION_SCENE, &[key]);
        assert!(
            s.laplacian.has_fast_path(),
            "periodic lattice has row stencils"
        );
        let x = pseudo_random(s.len());
        let mut y = vec![0.0; s.len()];
        g.bench_function(format!("{label}/serial CSR"), |b| {
            b.iter(|| s.laplacian.apply_csr_serial(black_box(&x), &mut y))
        });
        g.bench_function(format!("{label}/parallel CSR"), |b| {
            b.iter(|| s.laplacian.apply_csr(black_box(&x), &mut y))
        });
        g.bench_function(format!("{label}/row stencils"), |b| {
            b.iter(|| s.laplacian.apply(black_box(&x), &mut y))
        });
    }
    g.finish();
}

/// `prepare` with fresh coefficients on every call, then `solve` against fixed ones.
fn factorise_and_solve(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    solver: &mut dyn LinearSolver,
    n: usize,
) {
    let rhs = pseudo_random(n);
    let mut x = vec![0.0; n];
    let mut k = 0;
    g.bench_function(format!("{name}/factorise"), |b| {
        b.iter(|| {
            k += 1;
            let (a, c) = coefficients(k);
            solver.prepare(a, c).expect("factorises");
        })
    });
    let (a, c) = coefficients(0);
    solver.prepare(a, c).expect("factorises");
    g.bench_function(format!("{name}/solve"), |b| {
        b.iter(|| solver.solve(black_box(&rhs), &mut x).expect("solves"))
    });
}

fn solvers(cr: &mut Criterion) {
    let v = scene(VALIDATION_SCENE, &[]);
    let l = &v.lattice;
    let mut g = cr.benchmark_group("solver validation 100x100");
    let mut fft = FftSolver::new(
        &v.laplacian,
        &v.stencil,
        [l.counts[0], l.counts[1]],
        l.spacing,
    );
    factorise_and_solve(&mut g, "FFT", &mut fft, v.len());
    g.finish();

    let m = scene(MEMBRANE_SCENE, &[]);
    let n = m.len();
    let mut g = cr.benchmark_group("solver membrane 150x300");
    g.sample_size(10);
    let mut fb = FourierBanded::new(&m.laplacian, [150, 300], 0).expect("x-periodic strip");
    factorise_and_solve(&mut g, "Fourier-banded", &mut fb, n);
    let mut direct = Direct::new(m.laplacian.matrix()).expect("symbolic factorisation");
    factorise_and_solve(&mut g, "direct Cholesky", &mut direct, n);
    drop(direct);
    let mut cg = Cg::new(m.laplacian.matrix(), 1e-10, 10_000).expect("CG builds");
    factorise_and_solve(&mut g, "CG", &mut cg, n);
    g.finish();
}

/// One step of each scheme from the scene's initial field: explicit Euler repeated from the state
/// the last step left, the semi-implicit schemes (fixed dt = 1) from a fresh stepper each time.
fn steps(cr: &mut Criterion) {
    for (group, text) in [
        ("step validation 100x100", VALIDATION_SCENE),
        ("step membrane 150x300", MEMBRANE_SCENE),
    ] {
        let s = scene(text, &[]);
        let c0 = s.initial_field().expect("initial field");
        let mut g = cr.benchmark_group(group);
        g.sample_size(20);
        let mut ex = Explicit::new(&s, 1e-3);
        let mut c = c0.clone();
        g.bench_function("explicit Euler dt=0.001", |b| {
            b.iter(|| ex.step(&mut c, f64::MAX).expect("explicit step"))
        });
        for order in ["1", "2"] {
            let imp = scene(
                text,
                &[
                    "time.scheme=semi_implicit",
                    "time.adaptive=false",
                    "time.dt=1.0",
                    &format!("time.order={order}"),
                ],
            );
            g.bench_function(format!("semi-implicit order {order} dt=1"), |b| {
                b.iter_batched_ref(
                    // One untimed step first: order 2 then has its history, and a cached
                    // factorisation is reused as in a run at fixed dt.
                    || {
                        let mut c = c0.clone();
                        let mut si = stepper(&imp, &c).expect("semi-implicit stepper");
                        si.step(&mut c, f64::MAX).expect("semi-implicit step");
                        (c, si)
                    },
                    |(c, si)| si.step(c, f64::MAX).expect("semi-implicit step"),
                    BatchSize::LargeInput,
                )
            });
        }
        g.finish();
    }
}

criterion_group!(benches, laplacian, solvers, steps);
criterion_main!(benches);
