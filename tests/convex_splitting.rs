//! The convex-splitting scheme (`time.scheme = "convex_splitting"`) against its guarantees and
//! against independent predictions: exact mass, c strictly inside (0, 1), a free energy that never
//! rises (order 1, every step), phase separation at any depth of quench and any step, the linear
//! growth rate from the operator's symbol, and the explicit reference pattern.

mod common;
use common::{config, scene};
use sphch::analysis::difference::pattern_error;
use sphch::config::{parse, Scheme};
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{convex_splitting::ConvexSplitting, explicit::Explicit, TimeStepper};
use sphch::kernel::{Kernel, QuinticSpline};
use sphch::linsolve::{fft::FftSolver, LinearSolver};
use sphch::model::PhaseDiagram;
use sphch::scene::Scene;

/// The convex-splitting stepper of a scene that asks for it.
fn convex(s: &Scene) -> Result<ConvexSplitting<'_>, sphch::error::Error> {
    match &s.config.time.scheme {
        Scheme::ConvexSplitting(step) => ConvexSplitting::new(s, step, &s.config.solver),
        other => panic!("not a convex-splitting scene: {other:?}"),
    }
}
use std::f64::consts::PI;

/// What a checked run saw.
struct Checked {
    c: Vec<f64>,
    steps: u64,
    newton: u64,
    /// Largest relative rise of F over one accepted step (order-1 energy stability).
    worst_rise: f64,
    c_min: f64,
    c_max: f64,
}

/// Run to `t_end`, checking after every accepted step: mass to 1e-12 relative, c strictly inside
/// (0, 1), at least one Newton iteration (converged: a step whose Newton fails is rejected or,
/// with a fixed step, an error), and the largest relative rise of F.
fn run_checked(s: &Scene, t_end: f64, every: f64) -> Checked {
    let mut c = s.initial_field().unwrap();
    let m0 = mass(s, &c);
    let mut lc = vec![0.0; c.len()];
    let mut f_prev = energy(s, &c, &mut lc);
    let mut st = convex(s).unwrap();
    let mut out = Checked {
        c: vec![],
        steps: 0,
        newton: 0,
        worst_rise: f64::NEG_INFINITY,
        c_min: 1.0,
        c_max: 0.0,
    };
    let mut t_out = every.min(t_end);
    while st.time() < t_end - 1e-9 {
        let r = st
            .step(&mut c, t_out)
            .unwrap_or_else(|e| panic!("{}: {e}", st.describe()));
        if st.time() >= t_out - 1e-9 {
            t_out = (t_out + every).min(t_end);
        }
        assert!(r.newton_iterations >= 1);
        out.newton += r.newton_iterations;
        let m = mass(s, &c);
        assert!(
            ((m - m0) / m0).abs() < 1e-12,
            "mass drift {:e} at t = {}",
            (m - m0) / m0,
            st.time()
        );
        let (lo, hi) = c
            .iter()
            .fold((1.0f64, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(
            lo > 0.0 && hi < 1.0,
            "c in [{lo:e}, {hi}] at t = {}",
            st.time()
        );
        out.c_min = lo;
        out.c_max = hi;
        let f = energy(s, &c, &mut lc);
        out.worst_rise = out.worst_rise.max((f - f_prev) / f_prev.abs());
        f_prev = f;
    }
    out.steps = st.steps();
    out.c = c;
    out
}

fn box_scene(n: usize, extra: &[&str]) -> Scene {
    let particles = format!("domain.particles=[{n},{n}]");
    let mut o = vec![
        "time.scheme=convex_splitting",
        particles.as_str(),
        "output.vtk_times=[]",
    ];
    o.extend_from_slice(extra);
    scene(&o)
}

#[test]
fn order_one_conserves_mass_stays_inside_and_never_raises_the_energy() {
    let s = box_scene(
        40,
        &[
            "time.adaptive=false",
            "time.order=1",
            "time.dt=1.0",
            "time.t_end=300.0",
        ],
    );
    let r = run_checked(&s, 300.0, 50.0);
    assert!(r.worst_rise <= 1e-12, "F rose by {:e}", r.worst_rise);
    assert!(r.c_max > 0.9, "separated: c_max = {}", r.c_max);
}

#[test]
fn adaptive_order_two_conserves_mass_and_stays_inside() {
    let s = box_scene(40, &["time.adaptive=true", "time.t_end=200.0"]);
    let r = run_checked(&s, 200.0, 50.0);
    assert!(r.c_max > 0.9, "separated: c_max = {}", r.c_max);
    assert!(r.newton >= 2 * r.steps);
}

/// kBT = 0.05: binodal 2·10⁻⁹, f0'' there 2.5·10⁷. The linearly stabilised scheme freezes here
/// (issue 10); this one separates.
#[test]
fn deep_quench_separates_by_t_500() {
    let s = box_scene(
        32,
        &[
            "model.kbt=0.05",
            "time.adaptive=false",
            "time.order=1",
            "time.dt=2.0",
            "time.t_end=500.0",
        ],
    );
    let b = PhaseDiagram::of(&*s.free_energy).unwrap().binodal.0;
    let r = run_checked(&s, 500.0, 50.0);
    assert!(r.worst_rise <= 1e-12, "F rose by {:e}", r.worst_rise);
    assert!(
        r.c_max > 0.99 && r.c_min < (2.0 * b).max(1e-3),
        "c in [{:e}, {}], binodal {b:e}",
        r.c_min,
        r.c_max
    );
}

/// The full-size deep quench, adaptive order 2 (439 s here, on a machine shared with two builds).
#[test]
#[ignore]
fn deep_quench_separates_by_t_500_full_box() {
    let s = scene(&[
        "time.scheme=convex_splitting",
        "model.kbt=0.05",
        "time.t_end=500.0",
        "output.vtk_times=[]",
    ]);
    let b = PhaseDiagram::of(&*s.free_energy).unwrap().binodal.0;
    let r = run_checked(&s, 500.0, 50.0);
    assert!(
        r.c_max > 0.99 && r.c_min < (2.0 * b).max(1e-3),
        "c in [{:e}, {}]",
        r.c_min,
        r.c_max
    );
}

/// Fixed Δt = 10 and 100, orders 1 and 2, to t = 3000 with `output.every` = Δt: bounded,
/// positive, energy-stable (order 1: every step; order 2: F at the end below F at the start), and
/// separated (c_max > 0.9), where SBDF1 at Δt = 100 does not begin to separate.
#[test]
fn any_fixed_step_is_stable_and_separates() {
    for dt in [10.0, 100.0] {
        for order in [1, 2] {
            let dt_key = format!("time.dt={dt}");
            let order_key = format!("time.order={order}");
            let every = format!("output.every={dt}");
            let s = box_scene(
                40,
                &[
                    "time.adaptive=false",
                    &dt_key,
                    &order_key,
                    &every,
                    "time.t_end=3000.0",
                ],
            );
            let mut lc = vec![0.0; s.len()];
            let f0 = energy(&s, &s.initial_field().unwrap(), &mut lc);
            let r = run_checked(&s, 3000.0, dt);
            let f1 = energy(&s, &r.c, &mut lc);
            if order == 1 {
                assert!(
                    r.worst_rise <= 1e-12,
                    "Δt {dt}: F rose by {:e}",
                    r.worst_rise
                );
            }
            assert!(f1 < f0, "Δt {dt} order {order}: F {f0} → {f1}");
            assert!(
                r.c_max > 0.9,
                "Δt {dt} order {order}: not separated, c_max = {}",
                r.c_max
            );
        }
    }
}

/// Order 2 at a fixed step: the modified energy of Chen, Wang, Wang & Wise's BDF2 proof,
/// `Ẽⁿ⁺¹ = F(cⁿ⁺¹) + ‖cⁿ⁺¹ − cⁿ‖²_{H⁻¹}/(4 Δt M) + (ℓ/2) ‖cⁿ⁺¹ − cⁿ‖²` (V-weighted norms,
/// ‖a‖²_{H⁻¹} = ⟨a, (−L)⁺ a⟩, ℓ = 2ω the concave part's curvature, Ẽ⁰ = F(c⁰)), falls on every
/// step. It is what the Douglas–Dupont term A = ℓ²/16 buys: the proof needs
/// (ℓ/2)‖a‖² ≤ ‖a‖²_{H⁻¹}/(Δt M) + A Δt M ‖a‖²_{H¹}. F itself may rise in a step.
/// Δt = 1 and 10, and a deep quench (kBT = 0.05, Δt = 2, where Newton used to stall at t = 34
/// before the preconditioner took Jacobi rows mid-step), each from t = 0 through separation.
/// Measured: Ẽ never rose (largest relative change −7.8e-9); F rose in a step at Δt = 1; with
/// the concave part extrapolated by 3r instead of r, Ẽ rises by 7.8 %.
#[test]
fn order_two_modified_energy_never_rises() {
    for (dt, kbt) in [(1.0, 0.21), (10.0, 0.21), (2.0, 0.05)] {
        let dt_key = format!("time.dt={dt}");
        let kbt_key = format!("model.kbt={kbt}");
        let s = box_scene(
            32,
            &[
                "time.adaptive=false",
                "time.order=2",
                &dt_key,
                &kbt_key,
                "time.t_end=1000.0",
            ],
        );
        let n = s.len();
        let (v, m) = (&s.volume, s.mobility);
        let ell = s.free_energy.cave_curvature();
        assert!(ell > 0.0);
        let mut pinv = FftSolver::new(&s.laplacian, &s.stencil, [32, 32], 1.0);
        let mut c = s.initial_field().unwrap();
        let mut lc = vec![0.0; n];
        let mut modified = energy(&s, &c, &mut lc);
        let (mut prev, mut a, mut ka) = (c.clone(), vec![0.0; n], vec![0.0; n]);
        let mut st = convex(&s).unwrap();
        let (mut worst, mut f_rose, mut c_max): (f64, bool, f64) = (f64::NEG_INFINITY, false, 0.0);
        let mut f_prev = modified;
        while st.time() < 1000.0 - 1e-9 {
            st.step(&mut c, 1000.0).unwrap();
            for i in 0..n {
                a[i] = c[i] - prev[i];
            }
            assert!(pinv.pseudo_inverse(&a, &mut ka));
            let (mut hm1, mut l2) = (0.0, 0.0);
            for i in 0..n {
                hm1 += v[i] * a[i] * ka[i];
                l2 += v[i] * a[i] * a[i];
            }
            let f = energy(&s, &c, &mut lc);
            let next = f + hm1 / (4.0 * dt * m) + 0.5 * ell * l2;
            worst = worst.max((next - modified) / modified.abs());
            f_rose |= f > f_prev;
            (modified, f_prev) = (next, f);
            prev.copy_from_slice(&c);
            c_max = c.iter().fold(c_max, |a, &b| a.max(b));
        }
        assert!(
            worst <= 1e-12,
            "Δt = {dt}, kBT = {kbt}: the modified energy rose by {worst:e} of itself"
        );
        // Not a vacuous pass: the run crossed the separation, where the energy falls fastest.
        assert!(c_max > 0.9, "Δt = {dt}, kBT = {kbt}: c_max = {c_max}");
        eprintln!("Δt = {dt}, kBT = {kbt}: largest relative change of Ẽ {worst:e}, F rose in a step: {f_rose}");
    }
}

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

/// The growth rate of a single mode of amplitude 1e-6 on c0 = 0.4 over t = 4, with the stepper
/// the scene asks for, against σ(k) = M l(k)(f0''(c0) − κ l(k)), l(k) < 0 the eigenvalue of L
/// from the stencil.
fn single_mode_rate_error(kbt: f64, sets: &[&str]) -> f64 {
    let (nx, ny, m) = (35, 20, 3);
    let particles = format!("domain.particles=[{nx},{ny}]");
    let kbt_key = format!("model.kbt={kbt}");
    let mut o = vec![
        particles.as_str(),
        kbt_key.as_str(),
        "initial.amplitude=0.0",
        "time.t_end=4.0",
        "output.vtk_times=[]",
    ];
    o.extend_from_slice(sets);
    let s = scene(&o);
    let k = [2.0 * PI * m as f64 / nx as f64, 0.0];
    let mode: Vec<f64> = s
        .positions
        .iter()
        .map(|p| (k[0] * (p[0] - 0.5)).cos())
        .collect();
    let mut c: Vec<f64> = mode.iter().map(|m| 0.4 + 1e-6 * m).collect();
    let amp = |c: &[f64]| c.iter().zip(&mode).map(|(c, m)| (c - 0.4) * m).sum::<f64>();
    let a0 = amp(&c);
    let mut st = sphch::run::stepper(&s, &c).unwrap();
    let t = 4.0;
    while st.time() < t - 1e-9 {
        st.step(&mut c, t).unwrap();
    }
    let rate = (amp(&c) / a0).ln() / t;
    let l = symbol(&QuinticSpline::with_support(3.1, 2), k);
    // ω = 1, κ = 2, M = 1 (the validation scene); l = L's eigenvalue, negative.
    let f2 = -2.0 + kbt / (0.4 * 0.6);
    let sigma = l * (f2 - 2.0 * l);
    assert!(sigma > 0.0);
    rate / sigma - 1.0
}

/// A single mode grows at σ(k) within 1 % at every depth of quench: convex splitting at a fixed
/// Δt = 0.01, and the default scheme (auto, adaptive) whatever it picks there.
#[test]
fn single_mode_grows_at_the_discrete_rate_at_every_depth() {
    for kbt in [0.15, 0.12, 0.1, 0.05] {
        let fixed = single_mode_rate_error(
            kbt,
            &[
                "time.scheme=convex_splitting",
                "time.adaptive=false",
                "time.dt=0.01",
            ],
        );
        assert!(
            fixed.abs() < 0.01,
            "kBT {kbt}, Δt = 0.01: rate off by {fixed:e}"
        );
        let default = single_mode_rate_error(kbt, &[]);
        assert!(
            default.abs() < 0.01,
            "kBT {kbt}, default scheme: rate off by {default:e}"
        );
    }
}

/// Flory–Huggins with chain length 100 (χ = 0.8 > χ_c = 0.605, c0 = 0.2; binodal 1.65e-5 and
/// 0.508): separates, with the lean phase positive at every particle on every step.
#[test]
fn flory_huggins_long_chains_separate_with_a_positive_lean_phase() {
    let text = sphch::config::VALIDATION_SCENE
        .replace(
            "free_energy = \"regular_solution\"",
            "free_energy = \"flory_huggins\"",
        )
        .replace("omega = 1.0", "n1 = 100.0\nn2 = 1.0\nchi = 0.8")
        .replace("kbt = 0.21", "kbt = 1.0")
        .replace("c0 = 0.4", "c0 = 0.2");
    let cfg = parse(
        &text,
        "flory-huggins",
        &[
            "time.scheme=convex_splitting".into(),
            "domain.particles=[40,40]".into(),
            "time.t_end=1000.0".into(),
            "output.vtk_times=[]".into(),
        ],
    )
    .unwrap();
    let s = Scene::build(cfg).unwrap();
    let pd = PhaseDiagram::of(&*s.free_energy).unwrap();
    assert!((pd.binodal.0 - 1.65e-5).abs() < 0.05e-5, "{pd:?}");
    let r = run_checked(&s, 1000.0, 100.0);
    assert!(
        r.c_min > 0.0 && r.c_min < 1e-3 && r.c_max > 0.4,
        "c in [{:e}, {}]",
        r.c_min,
        r.c_max
    );
}

/// The same Flory–Huggins mixture as a flat stripe (`initial.kind = "layers"`, periodic, so two
/// flat interfaces and no curvature): at equilibrium both phases sit at the common-tangent
/// binodal of `model::PhaseDiagram`, the rich one within 1e-3 and the lean one within 1 %
/// (measured: 1.8e-4 below 0.50841, and 0.08 % below 1.6536e-5, at t = 3000).
#[test]
fn flory_huggins_flat_stripe_reaches_the_binodal() {
    let text = sphch::config::VALIDATION_SCENE
        .replace(
            "free_energy = \"regular_solution\"",
            "free_energy = \"flory_huggins\"",
        )
        .replace("omega = 1.0", "n1 = 100.0\nn2 = 1.0\nchi = 0.8")
        .replace("kbt = 0.21", "kbt = 1.0");
    let cfg = parse(
        &text,
        "flory-huggins-stripe",
        &[
            "time.scheme=convex_splitting".into(),
            "domain.particles=[8,80]".into(),
            "initial.kind=layers".into(),
            "initial.amplitude=0.0".into(),
            "initial.layers=[{y_max=20.0,c0=2e-5},{y_max=60.0,c0=0.45},{c0=2e-5}]".into(),
            "time.t_end=3000.0".into(),
            "output.vtk_times=[]".into(),
        ],
    )
    .unwrap();
    let s = Scene::build(cfg).unwrap();
    let pd = PhaseDiagram::of(&*s.free_energy).unwrap();
    let r = run_checked(&s, 3000.0, 100.0);
    let (lean, rich) = pd.binodal;
    assert!(
        (r.c_max - rich).abs() < 1e-3 && (r.c_min / lean - 1.0).abs() < 0.01,
        "c in [{:e}, {}], binodal {lean:e} / {rich}",
        r.c_min,
        r.c_max
    );
}

/// At the default tolerance, adaptive order 2 convex splitting is within 1 % of the explicit
/// Δt = 0.001 pattern at t = 50 on the validation scene (at kBT = 0.21 the default scheme is
/// SBDF2, tested in tests/semi_implicit.rs).
#[test]
fn adaptive_order_two_matches_the_explicit_pattern_at_t_50() {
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
    let s = scene(&[
        "time.scheme=convex_splitting",
        "time.adaptive=true",
        "time.t_end=50.0",
        "output.vtk_times=[]",
    ]);
    let r = run_checked(&s, t, 10.0);
    let err = pattern_error(&r.c, &reference);
    assert!(err < 0.01, "pattern error {err} after {} steps", r.steps);
}

/// The explicit pattern of a scene at `t`, with step `dt`: the field and the wall time.
fn explicit_pattern(s: &Scene, dt: f64, t: f64) -> (Vec<f64>, f64) {
    let wall = std::time::Instant::now();
    let mut c = s.initial_field().unwrap();
    let mut ex = Explicit::new(s, dt);
    while ex.time() < t - 1e-9 {
        ex.step(&mut c, t).unwrap();
    }
    (c, wall.elapsed().as_secs_f64())
}

/// The deep quench kBT = 0.12 with the default scheme as a run meets it (`"auto"`, which picks
/// convex splitting, adaptive order 2 at the default tol, one output at t = 50): within 1 % of
/// the explicit pattern at t = 50. The reference is explicit Euler at Δt = 2.5e-4 (the explicit
/// limit there is 1.1e-3), checked against Δt = 1.25e-4: their difference must stay below a
/// tenth of the 1 % it judges. About 3 minutes (two explicit runs of 2·10⁵ and 4·10⁵ steps);
/// the numbers are in results/stiff/README.md, "Accuracy at kBT = 0.12".
#[test]
#[ignore]
fn default_scheme_matches_the_explicit_pattern_at_t_50_at_kbt_0_12() {
    let t = 50.0;
    let s = scene(&["model.kbt=0.12", "time.t_end=50.0", "output.vtk_times=[]"]);
    assert!(matches!(s.config.time.scheme, Scheme::Auto(_)));

    let (reference, wall_ref) = explicit_pattern(&s, 2.5e-4, t);
    let (fine, wall_fine) = explicit_pattern(&s, 1.25e-4, t);
    let self_diff = pattern_error(&reference, &fine);
    eprintln!(
        "explicit: dt = 2.5e-4 {wall_ref:.1} s, dt = 1.25e-4 {wall_fine:.1} s, \
         difference {self_diff:e}"
    );
    assert!(
        self_diff < 1e-3,
        "reference off its half step by {self_diff:e}"
    );

    let wall = std::time::Instant::now();
    let mut c = s.initial_field().unwrap();
    let m0 = mass(&s, &c);
    let mut st = sphch::run::stepper(&s, &c).unwrap();
    let what = st.describe();
    assert!(
        what.starts_with("convex splitting order 2 (adaptive, tol = 0.000005)"),
        "auto picked {what}"
    );
    while st.time() < t - 1e-9 {
        st.step(&mut c, t).unwrap();
        let m = mass(&s, &c);
        assert!(
            ((m - m0) / m0).abs() < 1e-12,
            "mass drift at t = {}",
            st.time()
        );
        assert!(
            c.iter().all(|&v| v > 0.0 && v < 1.0),
            "c left (0, 1) at t = {}",
            st.time()
        );
    }
    let err = pattern_error(&c, &reference);
    eprintln!(
        "{what}: {} steps, {:.1} s, pattern error {err:e} (against dt = 1.25e-4: {:e})",
        st.steps(),
        wall.elapsed().as_secs_f64(),
        pattern_error(&c, &fine)
    );
    assert!(err < 0.01, "pattern error {err} after {} steps", st.steps());
}

/// A saved and restored stepper continues bitwise as the one that was never stopped.
#[test]
fn restored_state_continues_bitwise() {
    for order in ["time.order=1", "time.order=2"] {
        let s = box_scene(24, &["time.adaptive=true", "time.t_end=40.0", order]);
        let mut c = s.initial_field().unwrap();
        let mut a = convex(&s).unwrap();
        for _ in 0..30 {
            a.step(&mut c, 40.0).unwrap();
        }
        let state = a.save_state();
        let mut b = convex(&s).unwrap();
        b.restore_state(&state, &c).unwrap();
        assert_eq!(b.save_state(), state);
        let mut c2 = c.clone();
        for _ in 0..10 {
            let ra = a.step(&mut c, 40.0).unwrap();
            let rb = b.step(&mut c2, 40.0).unwrap();
            assert_eq!(ra.dt, rb.dt);
        }
        assert_eq!(c, c2, "{order}");
    }
}

#[test]
fn the_double_well_is_refused_with_a_clear_error() {
    let text = sphch::config::VALIDATION_SCENE
        .replace(
            "free_energy = \"regular_solution\"",
            "free_energy = \"double_well\"",
        )
        .replace("omega = 1.0", "rho_s = 5.0\nc_alpha = 0.3\nc_beta = 0.7")
        .replace("kbt = 0.21\n", "");
    let err = parse(&text, "dw", &["time.scheme=convex_splitting".into()])
        .expect_err("refused")
        .to_string();
    assert!(
        err.contains("time.scheme") && err.contains("double well"),
        "{err}"
    );
    let _ = config(&["time.scheme=convex_splitting"]);
}
