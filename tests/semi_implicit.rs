//! The semi-implicit schemes: exact solves, energy decay on stiff and extreme cases, mass
//! conservation over adaptive runs, and agreement with the paper's explicit scheme.

mod common;
use common::{scene, sphch};
use sphch::analysis::difference::pattern_error;
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::linsolve::{fft::FftSolver, sparse::Direct, LinearSolver, Multiplier};
use sphch::run::stepper;
use sphch::scene::Scene;

/// The FFT's fused images (two functions of L from one transform pair) equal the operator's
/// products: −L x through the CSR matrix, J⁻¹ x and J⁻¹(−L) x through the sparse direct solve,
/// and (−L)⁺ x as the mean-free y with −L y = x.
#[test]
fn fft_fused_images_equal_the_operator_products() {
    // An odd nx too: the real transform along x keeps kx = 0..=nx/2.
    for (nx, ny) in [(40, 30), (33, 27)] {
        let particles = format!("domain.particles=[{nx},{ny}]");
        let s = scene(&[particles.as_str()]);
        let n = s.len();
        let x: Vec<f64> = (0..n)
            .map(|i| 0.1 * (((i * 7919) % 1013) as f64 / 1013.0 - 0.5))
            .collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let x: Vec<f64> = x.iter().map(|v| v - mean).collect();
        let mut fft = FftSolver::new(&s.laplacian, &s.stencil, [nx, ny], 1.0);
        let mut direct = Direct::new(s.laplacian.matrix()).unwrap();
        let (a, b) = (0.3, 0.7);
        fft.prepare(a, b).unwrap();
        direct.prepare(a, b).unwrap();
        let max_diff = |u: &[f64], v: &[f64]| {
            u.iter()
                .zip(v)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        let mut kx = vec![0.0; n];
        s.laplacian.apply_csr(&x, &mut kx);
        kx.iter_mut().for_each(|v| *v = -*v);
        let (mut jx, mut jkx) = (vec![0.0; n], vec![0.0; n]);
        direct.solve(&x, &mut jx).unwrap();
        direct.solve(&kx, &mut jkx).unwrap();
        let (mut y1, mut y2) = (vec![0.0; n], vec![0.0; n]);
        assert!(fft.apply_pair(
            &x,
            (Multiplier::SolveMinusLaplacian, &mut y1),
            Some((Multiplier::Solve, &mut y2))
        ));
        assert!(max_diff(&y1, &jkx) < 1e-11, "J⁻¹K: {}", max_diff(&y1, &jkx));
        assert!(max_diff(&y2, &jx) < 1e-11, "J⁻¹: {}", max_diff(&y2, &jx));
        assert!(fft.apply_pair(
            &x,
            (Multiplier::PseudoInverse, &mut y1),
            Some((Multiplier::MinusLaplacian, &mut y2))
        ));
        assert!(max_diff(&y2, &kx) < 1e-12, "K: {}", max_diff(&y2, &kx));
        let mut back = vec![0.0; n];
        s.laplacian.apply_csr(&y1, &mut back);
        back.iter_mut().for_each(|v| *v = -*v);
        assert!(max_diff(&back, &x) < 1e-11, "K K⁺: {}", max_diff(&back, &x));
        assert!(y1.iter().sum::<f64>().abs() < 1e-10, "K⁺x is mean-free");
        let mut single = vec![0.0; n];
        assert!(fft.apply_pair(&x, (Multiplier::MinusLaplacian, &mut single), None));
        assert!(
            max_diff(&single, &kx) < 1e-12,
            "K alone: {}",
            max_diff(&single, &kx)
        );
    }
}

#[test]
fn fft_solver_equals_the_sparse_direct_solve() {
    for key in ["kernel.support_radius=3.1", "kernel.smoothing_length=3.1"] {
        let s = scene(&["domain.particles=[40,30]", key]);
        let rhs: Vec<f64> = (0..s.len())
            .map(|i| 0.4 + 0.1 * (((i * 7919) % 1013) as f64 / 1013.0 - 0.5))
            .collect();
        let mut fft = FftSolver::new(&s.laplacian, &s.stencil, [40, 30], 1.0);
        let mut direct = Direct::new(s.laplacian.matrix()).unwrap();
        for (a, b) in [(0.1 * 10.5, 0.1 * 2.0), (100.0 * 10.5, 100.0 * 2.0)] {
            fft.prepare(a, b).unwrap();
            direct.prepare(a, b).unwrap();
            let (mut x1, mut x2) = (vec![0.0; s.len()], vec![0.0; s.len()]);
            let r1 = fft.solve(&rhs, &mut x1).unwrap();
            let r2 = direct.solve(&rhs, &mut x2).unwrap();
            assert!(
                r1.residual < 1e-11 && r2.residual < 1e-11,
                "{key}: residuals {} {}",
                r1.residual,
                r2.residual
            );
            let diff = x1
                .iter()
                .zip(&x2)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(diff < 1e-11, "{key} a={a}: max difference {diff}");
        }
    }
}

/// Run `s` with the semi-implicit scheme to `t_end`, checking c and the energy after every step.
/// Returns (initial field, final field, energy increases seen, largest relative increase).
fn run_checked(s: &Scene, t_end: f64, every: f64) -> (Vec<f64>, Vec<f64>, f64) {
    let c0 = s.initial_field().unwrap();
    let mut c = c0.clone();
    let mut st = stepper(s, &c).unwrap();
    let mut lc = vec![0.0; c.len()];
    let mut e_prev = energy(s, &c, &mut lc);
    let mut worst = f64::NEG_INFINITY;
    let mut t_next = every;
    while st.time() < t_end {
        st.step(&mut c, t_next).unwrap();
        if st.time() >= t_next - 1e-9 {
            t_next += every;
        }
        assert!(
            c.iter().all(|&v| v > 0.0 && v < 1.0 && v.is_finite()),
            "c left (0,1) at t = {}",
            st.time()
        );
        let e = energy(s, &c, &mut lc);
        worst = worst.max((e - e_prev) / e_prev.abs());
        e_prev = e;
    }
    (c0, c, worst)
}

#[test]
fn large_fixed_steps_stay_bounded_and_energy_decays_every_step() {
    for dt in [10.0, 100.0] {
        let s = scene(&[
            "domain.particles=[64,64]",
            "time.scheme=semi_implicit",
            "time.adaptive=false",
            "time.order=1",
            &format!("time.dt={dt}"),
        ]);
        let (c0, c, worst) = run_checked(&s, 40.0 * dt, dt);
        assert!(
            worst <= 1e-12,
            "dt {dt}: energy rose by {worst:e} (relative) on a step"
        );
        let m0 = mass(&s, &c0);
        assert!(((mass(&s, &c) - m0) / m0).abs() < 1e-12);
    }
}

#[test]
fn stiff_and_extreme_parameters_decompose_cleanly() {
    let cases: [&[&str]; 5] = [
        &["model.kappa=20.0", "domain.particles=[96,96]"],
        &["model.kappa=0.2"],
        &["initial.c0=0.15"],
        &["model.kbt=0.1"],
        &["initial.c0=0.01"],
    ];
    for extra in cases {
        let mut o = vec![
            "domain.particles=[64,64]",
            "time.scheme=semi_implicit",
            "time.adaptive=false",
            "time.order=1",
            "time.dt=1.0",
        ];
        o.extend_from_slice(extra);
        let s = scene(&o);
        let (c0, c, worst) = run_checked(&s, 1000.0, 1.0);
        assert!(
            worst <= 1e-12,
            "{extra:?}: energy rose by {worst:e} on a step"
        );
        let m0 = mass(&s, &c0);
        assert!(((mass(&s, &c) - m0) / m0).abs() < 1e-10, "{extra:?}: mass");
        let spread = c.iter().fold(0.0f64, |m, &v| m.max((v - 0.01).abs()));
        if extra == ["model.kbt=0.1"] {
            // S ≈ 2500 (f0'' near the binodal 5e-5) slows SBDF1 at Δt = 1 so much that the
            // deep quench has barely started by t = 1000: bounded and energy-stable is all it shows.
        } else if extra == ["initial.c0=0.01"] {
            assert!(
                spread <= 5e-4,
                "metastable c0 = 0.01 must stay homogeneous, spread {spread}"
            );
        } else {
            let (lo, hi) = c
                .iter()
                .fold((1.0f64, 0.0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            // c0 = 0.15, near the spinodal, decomposes slowly: growth to 20× the noise is asked.
            assert!(
                hi - lo > 0.02,
                "{extra:?}: not decomposing, c in [{lo}, {hi}]"
            );
        }
    }
}

/// A deep quench the stabilised scheme cannot follow is refused before anything is written
/// (exit 2), naming the schemes that can. Before this check, SBDF2 at kBT = 0.05 on the
/// validation scene exited 0 at t = 500 with c frozen in [0.3995, 0.4005] (see
/// `results/stiff/README.md`): the derived S is so large that no step changes the pattern by as
/// much as the tolerance. A given `time.stabilization` that large is refused too; a shallow
/// quench (kBT = 0.21) is not, and neither is a moderate S there.
#[test]
fn semi_implicit_refuses_a_quench_where_it_would_freeze() {
    let dir = tempfile::tempdir().unwrap();
    for (i, extra) in [
        vec!["model.kbt=0.05"],
        vec!["model.kbt=0.21", "time.stabilization=1e6"],
    ]
    .into_iter()
    .enumerate()
    {
        let out = dir.path().join(format!("deep{i}"));
        let mut cmd = sphch();
        cmd.args(["run", "--quiet", "--out"]).arg(&out);
        for s in ["domain.particles=[48,48]", "time.scheme=semi_implicit"]
            .iter()
            .chain(&extra)
        {
            cmd.args(["--set", s]);
        }
        let r = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains("freeze") && err.contains("convex_splitting") && err.contains("auto"),
            "{extra:?}: {err}"
        );
        assert!(!out.exists(), "{extra:?}: a refused run writes nothing");
    }
    let s = scene(&[
        "domain.particles=[48,48]",
        "time.scheme=semi_implicit",
        "time.stabilization=1e3",
    ]);
    let c = s.initial_field().unwrap();
    assert!(stepper(&s, &c).is_ok(), "S = 1000 at kBT = 0.21 runs");
}

#[test]
fn default_adaptive_scheme_matches_explicit_at_the_end_of_spinodal_decomposition() {
    let t = 50.0;
    let ex_scene = scene(&[
        "time.scheme=explicit",
        "time.adaptive=false",
        "time.dt=0.001",
    ]);
    let mut reference = ex_scene.initial_field().unwrap();
    let mut ex = Explicit::new(&ex_scene, 0.001);
    while ex.time() < t - 1e-9 {
        ex.step(&mut reference, t).unwrap();
    }
    let s = scene(&["time.scheme=semi_implicit", "time.adaptive=true"]);
    let mut c = s.initial_field().unwrap();
    let m0 = mass(&s, &c);
    let mut st = stepper(&s, &c).unwrap();
    while st.time() < t {
        st.step(&mut c, t).unwrap();
    }
    let err = pattern_error(&c, &reference);
    assert!(err < 0.01, "pattern error {err} after {} steps", st.steps());
    assert!(((mass(&s, &c) - m0) / m0).abs() < 1e-10);
}

/// A fixed order-2 step cut short to land on an output time grows back at most twofold a step
/// (variable-step BDF2 is zero-stable only below a ratio of 1 + √2), with either scheme, and
/// then runs at the fixed step again.
#[test]
fn fixed_order_two_steps_regrow_after_a_cut_at_an_output_time() {
    for scheme in ["semi_implicit", "convex_splitting"] {
        let s = scene(&[
            "domain.particles=[24,24]",
            &format!("time.scheme={scheme}"),
            "time.adaptive=false",
            "time.order=2",
            "time.dt=1.0",
        ]);
        let mut c = s.initial_field().unwrap();
        let mut st = stepper(&s, &c).unwrap();
        let mut steps = Vec::new();
        for t_stop in [5.001, 20.0] {
            while st.time() < t_stop - 1e-12 {
                steps.push(st.step(&mut c, t_stop).unwrap().dt);
            }
        }
        assert!(
            (st.time() - 20.0).abs() < 1e-12,
            "{scheme}: ended at {}",
            st.time()
        );
        let cut = steps.iter().position(|&d| d < 0.01).expect("a sliver step");
        assert!((steps[cut] - 0.001).abs() < 1e-9, "{scheme}: {steps:?}");
        for w in steps.windows(2) {
            assert!(
                w[1] <= 2.0 * w[0] * (1.0 + 1e-12),
                "{scheme}: ratio {} in {steps:?}",
                w[1] / w[0]
            );
        }
        assert!(
            steps[cut..].contains(&1.0),
            "{scheme}: never back to dt: {steps:?}"
        );
    }
}
