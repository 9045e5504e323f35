//! The ternary convex-splitting scheme (issue #11, item 3) against what it must reproduce: the
//! 2×2 dispersion relation of a single mode (from the stencil's symbol, not the scheme), the
//! binary Flory–Huggins scheme in the binary limit, the tie-line of the phase diagram for flat
//! stripes, and the invariants — mass of each species to 1e-12, every fraction positive, the free
//! energy non-increasing at any step (order 1).

use sphch::config::{self, SceneConfig, TernaryMobility};
use sphch::diagnostics::ternary_energy;
use sphch::integrate::ternary::TernaryConvexSplitting;
use sphch::integrate::TimeStepper;
use sphch::model::ternary_phase_diagram::tie_line_through;
use sphch::model::Composition;
use sphch::scene::{Scene, TernaryScene};
use std::f64::consts::PI;
use std::path::Path;

/// configs/ternary-periodic.toml with `--set` overrides.
fn config(sets: &[&str]) -> SceneConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ternary-periodic.toml");
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    config::load(Some(&path), &sets).expect("valid scene").scene
}

fn scene(sets: &[&str]) -> TernaryScene {
    TernaryScene::build(config(sets)).expect("scene builds")
}

/// The scene with `sets` and the mobility `m` (`--set` cannot remove the file's `mobility = 1.0`,
/// so the typed model takes the composition-dependent form).
fn with_mobility(sets: &[String], m: TernaryMobility) -> TernaryScene {
    let refs: Vec<&str> = sets.iter().map(String::as_str).collect();
    let mut cfg = config(&refs);
    if let config::ModelConfig::Ternary(model) = &mut cfg.model {
        model.mobility = m;
    }
    TernaryScene::build(cfg).expect("scene builds")
}

fn fixed(order: u8, dt: f64) -> Vec<String> {
    vec![
        "time.adaptive=false".into(),
        format!("time.order={order}"),
        format!("time.dt={dt:?}"),
    ]
}

fn masses(s: &TernaryScene, phi: &[f64]) -> [f64; 2] {
    let n = s.len();
    let m = |f: &[f64]| f.iter().zip(&s.volume).map(|(x, v)| x * v).sum::<f64>();
    [m(&phi[..n]), m(&phi[n..])]
}

fn inside(phi: &[f64]) -> bool {
    let n = phi.len() / 2;
    (0..n).all(|i| phi[i] > 0.0 && phi[n + i] > 0.0 && 1.0 - phi[i] - phi[n + i] > 0.0)
}

/// Step `phi` to `t_end`, calling `each(phi)` after every accepted step.
fn advance(s: &TernaryScene, phi: &mut [f64], t_end: f64, mut each: impl FnMut(&[f64])) -> u64 {
    let mut st = TernaryConvexSplitting::for_scene(s, &s.config.time.scheme, &s.config.solver)
        .expect("stepper");
    while st.time() < t_end {
        st.step(phi, t_end).expect("step");
        each(phi);
    }
    st.steps()
}

/// The largest real eigenvalue of a 2×2 matrix with real eigenvalues.
fn largest_eigenvalue(a: [[f64; 2]; 2]) -> (f64, [f64; 2]) {
    let tr = a[0][0] + a[1][1];
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
    let sigma = 0.5 * tr + disc;
    // (A − σ) e = 0 from the row with the larger entries.
    let e = if (a[0][0] - sigma).abs() + a[0][1].abs() > (a[1][1] - sigma).abs() + a[1][0].abs() {
        [a[0][1], sigma - a[0][0]]
    } else {
        [sigma - a[1][1], a[1][0]]
    };
    let norm = e[0].hypot(e[1]);
    (sigma, [e[0] / norm, e[1] / norm])
}

/// A single mode cos(k x) along the growing eigenvector grows at the largest eigenvalue of
/// λ M (H − λ K), λ = λ(k) ≤ 0 the stencil's symbol (the linearised Eq. 16 per mode), within 1 %:
/// for M = I and for the composition-dependent M of a slow polymer (M at the mean composition).
#[test]
fn single_mode_grows_at_the_two_by_two_dispersion_rate() {
    let phi0 = [0.2, 0.4];
    for mobility in [
        TernaryMobility::Scalar(1.0),
        TernaryMobility::Composition { m_p: 0.2, m_n: 1.0 },
    ] {
        let sets = vec![
            "domain.particles=[64,8]".to_string(),
            "initial.amplitude=0.0".into(),
        ];
        let s = with_mobility(&sets, mobility);
        let fe = &s.free_energy;
        let c0 = Composition::from_pn(phi0);
        let h = fe.hessian_at(&c0);
        let m = s.mobility.at(&c0);
        let kappa = s.kappa;
        // The fastest lattice mode along x.
        let growth = |mode: usize| {
            let k = 2.0 * PI * mode as f64 / 64.0;
            let lam = s.stencil.symbol([k, 0.0, 0.0]);
            let b = [
                [h[0][0] - lam * kappa[0], h[0][1]],
                [h[1][0], h[1][1] - lam * kappa[1]],
            ];
            let mut a = [[0.0; 2]; 2];
            for i in 0..2 {
                for j in 0..2 {
                    a[i][j] = lam * (m[i][0] * b[0][j] + m[i][1] * b[1][j]);
                }
            }
            (largest_eigenvalue(a), k)
        };
        let mode = (1..32)
            .max_by(|&a, &b| growth(a).0 .0.total_cmp(&growth(b).0 .0))
            .unwrap();
        let ((sigma, e), k) = growth(mode);
        assert!(sigma > 1e-3, "mode {mode}: σ = {sigma}");
        // σΔt = 0.005, BDF2's error in the rate about (σΔt)²/3 relative.
        let mut sets = sets.clone();
        sets.extend(fixed(2, 0.005 / sigma));
        let s = with_mobility(&sets, mobility);
        let n = s.len();
        let eps = 1e-4;
        let mut phi = vec![0.0; 2 * n];
        let wave: Vec<f64> = s.positions.iter().map(|x| (k * x[0]).cos()).collect();
        for i in 0..n {
            phi[i] = phi0[0] + eps * e[0] * wave[i];
            phi[n + i] = phi0[1] + eps * e[1] * wave[i];
        }
        let amplitude = |phi: &[f64]| {
            let (mut a, mut w) = (0.0, 0.0);
            for i in 0..n {
                a += ((phi[i] - phi0[0]) * e[0] + (phi[n + i] - phi0[1]) * e[1]) * wave[i];
                w += wave[i] * wave[i];
            }
            a / w
        };
        let t = 2.0 / sigma;
        let a0 = amplitude(&phi);
        advance(&s, &mut phi, t, |_| {});
        let measured = (amplitude(&phi) / a0).ln() / t;
        assert!(
            (measured / sigma - 1.0).abs() < 0.01,
            "{mobility:?}: mode {mode}, measured σ = {measured}, dispersion relation {sigma}"
        );
    }
}

/// A number in [0, 1) from `i` (SplitMix64).
fn hash01(i: usize) -> f64 {
    let mut z = (i as u64).wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    (z ^ (z >> 31)) as f64 / 2f64.powi(64)
}

/// φ_N = 1e-8 everywhere, N a copy of S (n_n = n_s, χ_PN = χ_PS, χ_SN = 0): φ_P follows the
/// binary Flory–Huggins run (the binary scheme's own solver, the H⁻¹ form with CG) to 1e-6, through
/// spinodal decomposition. Both at `newton_tol` 1e-10: the growth from amplitude 1e-3 to 0.3
/// magnifies each step's solver error (9e-9 apart at the end; 1.5e-6 at the default 1e-8, whose
/// steps leave up to 1e-8 of φ (1 − φ) each).
#[test]
fn binary_limit_follows_the_binary_flory_huggins_run() {
    let dir = tempfile::tempdir().unwrap();
    let (nx, t_end, dt) = (32usize, 600.0, 1.0);
    let binary_file = dir.path().join("c.csv");
    let ternary_file = dir.path().join("phi.csv");
    let (mut b, mut t) = (String::from("x,y,c\n"), String::from("x,y,phi_p,phi_n\n"));
    for iy in 0..nx {
        for ix in 0..nx {
            let (x, y) = (ix as f64 + 0.5, iy as f64 + 0.5);
            // Noise of amplitude 1e-3 around 0.25, from a hash of the site.
            let c = 0.25 + 1e-3 * (2.0 * hash01(ix * 1000 + iy) - 1.0);
            b.push_str(&format!("{x},{y},{c:?}\n"));
            t.push_str(&format!("{x},{y},{c:?},1e-8\n"));
        }
    }
    std::fs::write(&binary_file, b).unwrap();
    std::fs::write(&ternary_file, t).unwrap();
    let common = |path: &Path| {
        let mut v = vec![
            format!("domain.particles=[{nx},{nx}]"),
            "initial.kind=file".into(),
            format!("initial.path=\"{}\"", path.display()),
            format!("time.t_end={t_end:?}"),
            "solver.newton_tol=1e-10".into(),
        ];
        v.extend(fixed(1, dt));
        v
    };
    let mut sets = common(&binary_file);
    sets.extend([
        "model.free_energy=flory_huggins".into(),
        "model.n1=20.0".into(),
        "model.n2=1.0".into(),
        "model.chi=1.0".into(),
        "model.kbt=1.0".into(),
        "model.kappa=2.0".into(),
        "time.scheme=convex_splitting".into(),
    ]);
    let bcfg = config::parse(config::VALIDATION_SCENE, "validation", &sets).unwrap();
    let binary = Scene::build(bcfg).unwrap();
    let mut c = binary.initial_field().unwrap();
    let mut st = sphch::run::stepper(&binary, &c).unwrap();
    while st.time() < t_end {
        st.step(&mut c, t_end).unwrap();
    }
    let mut sets = common(&ternary_file);
    sets.extend([
        "model.n_n=1.0".into(),
        "model.chi_ps=1.0".into(),
        "model.chi_pn=1.0".into(),
        "model.chi_sn=0.0".into(),
        "model.kappa_p=2.0".into(),
        "model.kappa_n=2.0".into(),
    ]);
    let refs: Vec<&str> = sets.iter().map(String::as_str).collect();
    let s = scene(&refs);
    let mut phi = s.initial_field().unwrap();
    advance(&s, &mut phi, t_end, |_| {});
    let n = s.len();
    let (lo, hi) = c
        .iter()
        .fold((1.0f64, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
    assert!(
        hi - lo > 0.3,
        "the binary run did not separate: [{lo}, {hi}]"
    );
    let worst = (0..n).map(|i| (phi[i] - c[i]).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "max |φ_P − c| = {worst:e}");
}

/// Order 1 at fixed Δt = 1, 10, 100 (and the slow-polymer mobility at Δt = 25): the mass of each
/// species to 1e-12, every fraction positive and F non-increasing on every step, and the mixture
/// separated after 100 steps or t = 1000 (not frozen).
#[test]
fn order_one_is_positive_conservative_and_energy_stable_at_any_step() {
    for (dt, slow) in [(1.0, false), (10.0, false), (100.0, false), (25.0, true)] {
        let mut sets: Vec<String> = vec!["domain.particles=[32,32]".into()];
        sets.extend(fixed(1, dt));
        let s = with_mobility(
            &sets,
            if slow {
                TernaryMobility::Composition {
                    m_p: 0.25,
                    m_n: 1.0,
                }
            } else {
                TernaryMobility::Scalar(1.0)
            },
        );
        let mut phi = s.initial_field().unwrap();
        let m0 = masses(&s, &phi);
        let mut scratch = vec![0.0; phi.len()];
        let mut e = ternary_energy(&s, &phi, &mut scratch);
        let e0 = e;
        // At least 100 steps: a large step's growth per step is bounded by the splitting.
        // A polymer four times slower separates about ten times later.
        let t_end = match (dt < 5.0, slow) {
            (_, true) => 10_000.0,
            (true, false) => 1000.0,
            (false, false) => (100.0 * dt).max(3000.0),
        };
        advance(&s, &mut phi, t_end, |phi| {
            assert!(inside(phi), "Δt = {dt}: left the simplex");
            let m = masses(&s, phi);
            for a in 0..2 {
                assert!(
                    ((m[a] - m0[a]) / m0[a]).abs() < 1e-12,
                    "Δt = {dt}: mass {a} drifted by {:e}",
                    (m[a] - m0[a]) / m0[a]
                );
            }
            let en = ternary_energy(&s, phi, &mut vec![0.0; phi.len()]);
            assert!(
                en <= e + 1e-12 * e.abs(),
                "Δt = {dt}, slow = {slow}: F rose from {e} to {en}"
            );
            e = en;
        });
        let n = s.len();
        let (lo, hi) = (0..n).fold((1.0f64, 0.0f64), |(l, h), i| (l.min(phi[i]), h.max(phi[i])));
        assert!(
            hi - lo > 0.3,
            "Δt = {dt}, slow = {slow}: φ_P in [{lo}, {hi}], not separated"
        );
        assert!(e < e0 - 1.0, "Δt = {dt}: F fell only from {e0} to {e}");
    }
}

/// Flat stripes 0.03 off the ends of the tie-line through (0.2, 0.4) (periodic, half the box
/// each, the mean on that tie-line): with the adaptive default (order 2) they relax to coexisting
/// bulk phases on the code's tie-line within 5e-3, and F does not rise between rows.
#[test]
fn flat_stripes_relax_to_the_tie_line() {
    let fe = config(&[]).model.ternary().unwrap().free_energy.clone();
    let tie = tie_line_through(&fe, [0.2, 0.4]).expect("two phases");
    let (a, b) = (tie.alpha, tie.beta);
    // Each stripe 0.03 off its end in φ_N, the mean unchanged: the stripes must move to coexist.
    let layers = format!(
        "initial.layers=[{{ y_max = 32.0, phi = [{:?}, {:?}] }}, {{ phi = [{:?}, {:?}] }}]",
        a.p,
        a.n + 0.03,
        b.p,
        b.n - 0.03
    );
    let s = scene(&[
        "domain.particles=[8,64]",
        "initial.kind=layers",
        &layers,
        "initial.amplitude=0.0",
    ]);
    let mut phi = s.initial_field().unwrap();
    let mut scratch = vec![0.0; phi.len()];
    let mut e = ternary_energy(&s, &phi, &mut scratch);
    let n = s.len();
    let mut st =
        TernaryConvexSplitting::for_scene(&s, &s.config.time.scheme, &s.config.solver).unwrap();
    for t in [50.0, 100.0, 200.0, 400.0, 800.0, 1600.0] {
        while st.time() < t {
            st.step(&mut phi, t).unwrap();
        }
        let en = ternary_energy(&s, &phi, &mut scratch);
        assert!(
            en <= e + 1e-12 * e.abs(),
            "t = {t}: F rose from {e} to {en}"
        );
        e = en;
    }
    // The middle rows of each stripe (y = 16.5 and 48.5): coexisting phases, so equal exchange
    // potentials and grand potentials (the definition, independent of how the diagram is found)...
    let at = |y: f64| {
        let i = s
            .positions
            .iter()
            .position(|p| (p[1] - y).abs() < 1e-9)
            .unwrap();
        Composition::from_pn([phi[i], phi[n + i]])
    };
    let (lean, rich) = (at(16.5), at(48.5));
    let (ml, mr) = (fe.mu_at(&lean), fe.mu_at(&rich));
    let (gl, gr) = (fe.grand_potential_at(&lean), fe.grand_potential_at(&rich));
    for (x, y, what) in [
        (ml[0], mr[0], "μ_P"),
        (ml[1], mr[1], "μ_N"),
        (gl, gr, "f − μ·φ"),
    ] {
        assert!(
            (x - y).abs() < 1e-4 * (1.0 + x.abs()),
            "{what}: {x} in the lean stripe, {y} in the rich one"
        );
    }
    // ... on the code's tie-line through their mean within 5e-3, and near the start's ends (the
    // interfaces' excess shifts the bulk along the binodal).
    let mid = [0.5 * (lean.p + rich.p), 0.5 * (lean.n + rich.n)];
    let through = tie_line_through(&fe, mid).expect("two phases");
    for (got, end) in [(lean, through.alpha), (rich, through.beta)] {
        let d = (got.p - end.p).abs().max((got.n - end.n).abs());
        assert!(
            d < 5e-3,
            "bulk {got:?} against the tie-line end {end:?}: {d:e}"
        );
    }
    for (got, start) in [(lean, a), (rich, b)] {
        let d = (got.p - start.p).abs().max((got.n - start.n).abs());
        assert!(d < 2e-2, "bulk {got:?} far from the start {start:?}: {d:e}");
        eprintln!(
            "bulk ({:.6}, {:.6}), start ({:.6}, {:.6}), {d:.2e} apart",
            got.p, got.n, start.p, start.n
        );
    }
}

/// The FFT's coupled solve of the two-field preconditioner, `(I − L A + L² B) x = r` with full
/// 2×2 matrices A, B: the product through the CSR operator gives r back to 1e-11 (odd nx, and 3D),
/// and a singular mode is refused rather than inverted.
#[test]
fn fft_coupled_solve_inverts_the_two_field_operator() {
    use sphch::linsolve::{fft::FftSolver, LinearSolver};
    for counts in [&[40, 30][..], &[33, 27], &[12, 10, 8]] {
        let particles = format!("domain.particles={counts:?}");
        let boundary = format!("domain.boundary={:?}", vec!["periodic"; counts.len()]);
        let s = scene(&[&particles, &boundary]);
        let n = s.len();
        let r: Vec<f64> = (0..2 * n).map(|i| hash01(i) - 0.5).collect();
        let (a, b) = ([[0.7, -0.4], [0.9, 2.0]], [[0.3, 0.1], [-0.2, 0.8]]);
        let mut fft = FftSolver::lattice(&s.laplacian, &s.stencil, counts, 1.0);
        assert!(fft.prepare_coupled(a, b));
        let mut x = vec![0.0; 2 * n];
        fft.solve_coupled(&r, &mut x).unwrap();
        // (I − L A + L² B) x, field by field through the CSR matrix.
        let (mut lx, mut llx) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
        for f in 0..2 {
            s.laplacian
                .apply_csr(&x[f * n..(f + 1) * n], &mut lx[f * n..(f + 1) * n]);
            let (l, ll) = (
                lx[f * n..(f + 1) * n].to_vec(),
                &mut llx[f * n..(f + 1) * n],
            );
            s.laplacian.apply_csr(&l, ll);
        }
        let mut worst = 0.0f64;
        for i in 0..n {
            for row in 0..2 {
                let y = x[row * n + i] - (a[row][0] * lx[i] + a[row][1] * lx[n + i])
                    + (b[row][0] * llx[i] + b[row][1] * llx[n + i]);
                worst = worst.max((y - r[row * n + i]).abs());
            }
        }
        assert!(worst < 1e-11, "{counts:?}: residual {worst:e}");
    }
    // 1 − λ α = 0 at the lattice mode (1, 0): that mode is singular, and the solver says no
    // (and then refuses to solve) rather than dividing by round-off.
    let s = scene(&["domain.particles=[16,16]"]);
    let mut fft = FftSolver::new(&s.laplacian, &s.stencil, [16, 16], 1.0);
    let l1 = s.stencil.symbol([2.0 * PI / 16.0, 0.0, 0.0]);
    assert!(!fft.prepare_coupled([[1.0 / l1, 0.0], [0.0, 1.0]], [[0.0; 2]; 2]));
    assert!(fft.solve_coupled(&[0.0; 512], &mut [0.0; 512]).is_err());
    assert!(fft.prepare_coupled([[0.5 / l1, 0.0], [0.0, 1.0]], [[0.0; 2]; 2]));
}

/// A constant mobility matrix with a strong off-diagonal, M = [[1, −2], [−2, 5]] (positive
/// semi-definite: eigenvalues 0.17 and 5.83), where (M H)_PP < 0: one solve per field with the
/// sparse direct solver (periodic) and with the Fourier-banded one (a free surface in y), adaptive
/// order 2 through separation: each species' mass to 1e-12, every fraction positive after every
/// step, F not rising between rows.
#[test]
fn matrix_mobility_on_the_per_field_solvers() {
    for extra in [
        &["solver.kind=direct"][..],
        &["domain.boundary=[\"periodic\", \"free_surface\"]"][..],
    ] {
        let mut sets = vec!["domain.particles=[16,16]".to_string()];
        sets.extend(extra.iter().map(|s| s.to_string()));
        let s = with_mobility(&sets, TernaryMobility::Matrix([[1.0, -2.0], [-2.0, 5.0]]));
        let mut phi = s.initial_field().unwrap();
        let m0 = masses(&s, &phi);
        let mut scratch = vec![0.0; phi.len()];
        let mut e = ternary_energy(&s, &phi, &mut scratch);
        let mut st =
            TernaryConvexSplitting::for_scene(&s, &s.config.time.scheme, &s.config.solver).unwrap();
        for t in (1..=7).map(|k| 100.0 * k as f64) {
            while st.time() < t {
                st.step(&mut phi, t).unwrap();
                assert!(inside(&phi), "{extra:?}: left the simplex");
            }
            let m = masses(&s, &phi);
            for a in 0..2 {
                assert!(
                    ((m[a] - m0[a]) / m0[a]).abs() < 1e-12,
                    "{extra:?}: mass {a}"
                );
            }
            let en = ternary_energy(&s, &phi, &mut scratch);
            assert!(
                en <= e + 1e-12 * e.abs(),
                "{extra:?}, t = {t}: F rose from {e} to {en}"
            );
            e = en;
        }
        let n = s.len();
        let (lo, hi) = (0..n).fold((1.0f64, 0.0f64), |(l, h), i| (l.min(phi[i]), h.max(phi[i])));
        assert!(
            hi - lo > 0.3,
            "{extra:?}: φ_P in [{lo}, {hi}], not separated"
        );
    }
}

/// 2×2 helpers for the stationary covariance below.
type M2 = [[f64; 2]; 2];
fn mul(a: M2, b: M2) -> M2 {
    [0, 1].map(|i| [0, 1].map(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j]))
}
fn transpose(a: M2) -> M2 {
    [[a[0][0], a[1][0]], [a[0][1], a[1][1]]]
}
fn inverse(a: M2) -> M2 {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    [
        [a[1][1] / det, -a[0][1] / det],
        [-a[1][0] / det, a[0][0] / det],
    ]
}

/// Thermal noise (Cahn–Hilliard–Cook) at a stable composition: the stationary variances of φ_P
/// and φ_N and their covariance match the linearised scheme's, within 5 %. The prediction is
/// made here per Fourier mode from the stencil's symbol λ(k): order 1 convex splitting is
/// x' = R (S x + ξ), R = (I − Δt λ (H_vex − λ K))⁻¹, S = I + Δt λ H_cave, ξ of covariance
/// 2εΔt(−λ)/V (M = I), whose fixed point C = R (S C Sᵀ + Q) Rᵀ is iterated to convergence; at
/// small Δt it tends to ε (H − λK)⁻¹/V, the Boltzmann weight exp(−F/ε). Wrong noise scaling
/// (a factor √2) or a noise that does not reach the solution fails by far more.
#[test]
fn thermal_noise_has_the_stationary_variance_of_the_scheme() {
    let (eps, dt, phi0) = (1e-4, 0.5, [0.1, 0.1]);
    let mut sets = vec![
        "domain.particles=[24,24]".to_string(),
        "initial.amplitude=0.0".into(),
        format!("initial.phi=[{}, {}]", phi0[0], phi0[1]),
        format!("model.noise={eps:e}"),
        "model.noise_seed=11".into(),
    ];
    sets.extend(fixed(1, dt));
    let s = with_mobility(&sets, TernaryMobility::Scalar(1.0));
    let n = s.len();
    let c0 = Composition::from_pn(phi0);
    let (hv, hc) = (
        s.free_energy.split().vex_hessian_at(&c0),
        s.free_energy.split().cave_hessian(),
    );
    let v = s.volume[0];
    let mut predicted = [[0.0; 2]; 2];
    for kx in 0..24 {
        for ky in 0..24 {
            if kx + ky == 0 {
                continue;
            }
            let k = [kx, ky].map(|m| 2.0 * PI * m as f64 / 24.0);
            let lam = s.stencil.symbol([k[0], k[1], 0.0]);
            let g = [0, 1].map(|i| {
                [0, 1].map(|j| {
                    let kk = if i == j { s.kappa[i] } else { 0.0 };
                    (i == j) as u8 as f64 - dt * lam * (hv[i][j] - lam * kk)
                })
            });
            let r = inverse(g);
            let sm = [0, 1].map(|i| [0, 1].map(|j| (i == j) as u8 as f64 + dt * lam * hc[i][j]));
            let q = 2.0 * eps * dt * (-lam) / v;
            let mut c = [[0.0; 2]; 2];
            for _ in 0..100_000 {
                let mut inner = mul(mul(sm, c), transpose(sm));
                inner[0][0] += q;
                inner[1][1] += q;
                let next = mul(mul(r, inner), transpose(r));
                let change = (0..4).map(|e| (next[e / 2][e % 2] - c[e / 2][e % 2]).abs());
                let done = change.fold(0.0, f64::max) < 1e-14 * next[0][0].abs();
                c = next;
                if done {
                    break;
                }
            }
            for (p, q) in predicted.iter_mut().flatten().zip(c.iter().flatten()) {
                *p += q / n as f64;
            }
        }
    }

    // Burn in for t = 200 (about four times the slowest mode's variance time), then average the
    // spatial (co)variances over t = 2000.
    let mut phi = s.initial_field().unwrap();
    let m0 = masses(&s, &phi);
    let mut st = TernaryConvexSplitting::for_scene(&s, &s.config.time.scheme, &s.config.solver)
        .expect("stepper");
    let mut measured = [[0.0; 2]; 2];
    let mut samples = 0;
    while st.time() < 2200.0 - 1e-9 {
        st.step(&mut phi, 2200.0).expect("step");
        assert!(inside(&phi));
        if st.time() <= 200.0 {
            continue;
        }
        let mean = [0, 1].map(|f| phi[f * n..(f + 1) * n].iter().sum::<f64>() / n as f64);
        for a in 0..2 {
            for b in 0..2 {
                let cov: f64 = (0..n)
                    .map(|i| (phi[a * n + i] - mean[a]) * (phi[b * n + i] - mean[b]))
                    .sum();
                measured[a][b] += cov / n as f64;
            }
        }
        samples += 1;
    }
    let m = masses(&s, &phi);
    for a in 0..2 {
        assert!(((m[a] - m0[a]) / m0[a]).abs() < 1e-12, "mass {a} drifted");
    }
    let measured = measured.map(|row| row.map(|x| x / samples as f64));
    let scale = (predicted[0][0] * predicted[1][1]).sqrt();
    for (a, b) in [(0, 0), (1, 1), (0, 1)] {
        let (got, want) = (measured[a][b], predicted[a][b]);
        eprintln!("C[{a}][{b}]: measured {got:e}, predicted {want:e}");
        let err = if a == b {
            (got / want - 1.0).abs()
        } else {
            (got - want).abs() / scale
        };
        assert!(err < 0.03, "C[{a}][{b}] = {got:e}, the scheme's {want:e}");
    }
}
