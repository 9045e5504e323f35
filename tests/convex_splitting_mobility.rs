//! Convex splitting with a degenerate mobility M(c) = m0 c(1−c) (`src/integrate/
//! newton/mobility.rs`) against its guarantees and independent predictions: exact mass,
//! c strictly inside (0, 1), a free energy that never rises at order 1 for any step, the linear
//! growth rate at M(c0) from the operator's symbol, GMRES against a dense elimination of the same
//! Newton system, a deep quench through the binary, and free-surface scenes with the banded and
//! sparse direct preconditioners.

mod common;
use common::{scene, sphch};
use sphch::config::Scheme;
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{convex_splitting::ConvexSplitting, TimeStepper};
use sphch::kernel::{Kernel, QuinticSpline};
use sphch::linsolve::fft::FftSolver;
use sphch::linsolve::gmres::Gmres;
use sphch::linsolve::LinearSolver;
use sphch::operators::MobilityLaplacian;
use sphch::scene::Scene;
use std::f64::consts::PI;

const DEGENERATE: &str = "model.mobility={ kind = \"degenerate\", m0 = 4.0 }";

fn convex(s: &Scene) -> ConvexSplitting<'_> {
    match &s.config.time.scheme {
        Scheme::ConvexSplitting(step) => ConvexSplitting::new(s, step, &s.config.solver).unwrap(),
        other => panic!("not a convex-splitting scene: {other:?}"),
    }
}

/// What a checked run saw.
struct Checked {
    c: Vec<f64>,
    steps: u64,
    /// Largest relative rise of F over one accepted step.
    worst_rise: f64,
    c_min: f64,
    c_max: f64,
}

/// Run to `t_end` with outputs every `every`, checking after every accepted step: mass to 1e-12
/// relative, c strictly inside (0, 1), Newton run (a step whose Newton fails is rejected or,
/// with a fixed step, an error that fails the test), and the largest relative rise of F.
fn run_checked(s: &Scene, t_end: f64, every: f64) -> Checked {
    let mut c = s.initial_field().unwrap();
    let m0 = mass(s, &c);
    let mut lc = vec![0.0; c.len()];
    let mut f_prev = energy(s, &c, &mut lc);
    let mut st = convex(s);
    assert!(
        st.describe().contains("variable mobility"),
        "{}",
        st.describe()
    );
    let mut out = Checked {
        c: vec![],
        steps: 0,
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
        assert!(r.newton_iterations >= 1 && r.solver_iterations >= 1);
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
        DEGENERATE,
    ];
    o.extend_from_slice(extra);
    scene(&o)
}

/// Order 1 at fixed Δt = 10 and 100 (and 1), kBT = 0.21 and 0.05 (binodal 2·10⁻⁹), 32 × 32:
/// mass, positivity and F non-increasing on every step to 1e-12, with no stabilisation — the
/// K_M⁺-norm argument of the module doc, for any Δt. The field must also move (F falls by 1 %).
#[test]
fn order_one_is_conservative_positive_and_energy_stable_at_any_step() {
    for kbt in [0.21, 0.05] {
        for (dt, t_end) in [(1.0, 100.0), (10.0, 500.0), (100.0, 3000.0)] {
            let keys = [
                format!("model.kbt={kbt}"),
                format!("time.dt={dt}"),
                format!("time.t_end={t_end}"),
            ];
            let mut o = vec!["time.adaptive=false", "time.order=1"];
            o.extend(keys.iter().map(String::as_str));
            let s = box_scene(32, &o);
            let mut lc = vec![0.0; s.len()];
            let f0 = energy(&s, &s.initial_field().unwrap(), &mut lc);
            let r = run_checked(&s, t_end, dt);
            assert!(
                r.worst_rise <= 1e-12,
                "kBT {kbt}, Δt {dt}: F rose by {:e}",
                r.worst_rise
            );
            let f1 = energy(&s, &r.c, &mut lc);
            assert!(
                f1 < 0.99 * f0,
                "kBT {kbt}, Δt {dt}: F {f0} → {f1}, c in [{:e}, {}]",
                r.c_min,
                r.c_max
            );
        }
    }
}

/// Order 2 at fixed Δt = 10 and 100 to t = 3000, kBT = 0.21: bounded, positive, conservative,
/// separated, F lower at the end than at the start (the second-order energy proof does not cover
/// a variable M). In deeper quenches (kBT ≤ 0.1) order 2 at these fixed steps stops with a
/// Newton failure: see the module doc of `integrate::newton::mobility`.
#[test]
fn order_two_runs_at_large_fixed_steps() {
    for (dt, t_end) in [(10.0, 3000.0), (100.0, 3000.0)] {
        let keys = [format!("time.dt={dt}"), format!("time.t_end={t_end}")];
        let mut o = vec!["time.adaptive=false", "time.order=2", "model.kbt=0.21"];
        o.extend(keys.iter().map(String::as_str));
        let s = box_scene(32, &o);
        let mut lc = vec![0.0; s.len()];
        let f0 = energy(&s, &s.initial_field().unwrap(), &mut lc);
        let r = run_checked(&s, t_end, dt);
        let f1 = energy(&s, &r.c, &mut lc);
        assert!(f1 < f0, "Δt {dt}: F {f0} → {f1}");
        assert!(r.c_max > 0.99, "Δt {dt}: c_max = {}", r.c_max);
        assert!(r.steps as f64 >= t_end / dt - 1e-9);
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

/// A single mode of amplitude 1e-6 on c0 grows at σ(k) = M(c0) l(k) (f0''(c0) − κ l(k)),
/// M(c0) = m0 c0(1 − c0), l(k) < 0 the stencil's eigenvalue: within 1 % at Δt = 0.01, orders
/// 1 and 2, for two depths of quench, two compositions and two m0.
#[test]
fn single_mode_grows_at_the_discrete_rate_at_the_mobility_of_c0() {
    let (nx, ny, mode) = (35, 20, 3);
    let k = [2.0 * PI * mode as f64 / nx as f64, 0.0];
    let l = symbol(&QuinticSpline::with_support(3.1, 2), k);
    for (kbt, c0, m0) in [(0.21, 0.4, 1.0), (0.05, 0.4, 4.0), (0.1, 0.3, 2.0)] {
        for order in [1, 2] {
            let keys = [
                format!("domain.particles=[{nx},{ny}]"),
                format!("model.kbt={kbt}"),
                format!("initial.c0={c0}"),
                format!("model.mobility={{ kind = \"degenerate\", m0 = {m0} }}"),
                format!("time.order={order}"),
                "time.scheme=convex_splitting".into(),
                "initial.amplitude=0.0".into(),
                "time.adaptive=false".into(),
                "time.dt=0.01".into(),
                "output.vtk_times=[]".into(),
            ];
            let keys: Vec<&str> = keys.iter().map(String::as_str).collect();
            let s = scene(&keys);
            let shape: Vec<f64> = s
                .positions
                .iter()
                .map(|p| (k[0] * (p[0] - 0.5)).cos())
                .collect();
            let mut c: Vec<f64> = shape.iter().map(|m| c0 + 1e-6 * m).collect();
            let amp = |c: &[f64]| c.iter().zip(&shape).map(|(c, m)| (c - c0) * m).sum::<f64>();
            let a0 = amp(&c);
            let mut st = convex(&s);
            let t = 4.0;
            while st.time() < t - 1e-9 {
                st.step(&mut c, t).unwrap();
            }
            let rate = (amp(&c) / a0).ln() / t;
            // ω = 1, κ = 2 (the validation scene): f0'' = −2ω + kBT/(c0(1 − c0)).
            let f2 = -2.0 + kbt / (c0 * (1.0 - c0));
            let sigma = m0 * c0 * (1.0 - c0) * l * (f2 - 2.0 * l);
            assert!(sigma > 0.0);
            assert!(
                (rate / sigma - 1.0).abs() < 0.01,
                "kBT {kbt}, c0 {c0}, m0 {m0}, order {order}: measured {rate}, predicted {sigma}"
            );
        }
    }
}

/// Gaussian elimination with partial pivoting of a dense row-major `a x = b`.
fn dense_solve(mut a: Vec<f64>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for col in 0..n {
        let p = (col..n)
            .max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))
            .unwrap();
        if p != col {
            for k in 0..n {
                a.swap(col * n + k, p * n + k);
            }
            b.swap(col, p);
        }
        let d = a[col * n + col];
        for i in col + 1..n {
            let f = a[i * n + col] / d;
            if f != 0.0 {
                for k in col..n {
                    a[i * n + k] -= f * a[col * n + k];
                }
                b[i] -= f * b[col];
            }
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[i * n + k] * x[k];
        }
        x[i] = s / a[i * n + i];
    }
    x
}

/// One Newton system `(I/τ − L_M (D − κ' L)) δ = rhs` of a 16 × 16 periodic scene, M from a
/// smooth two-phase field (c from 0.02 to 0.98) and D from a perturbed one: GMRES (one cycle of
/// 40 vectors) with the FFT preconditioner `τ J₀⁻¹` equals Gaussian elimination of the same
/// matrix, assembled here from L's entries and the pair rule ½(M_i + M_j) of Eq. 17, to 1e-10
/// (21 iterations). With the sign of the preconditioner's κ' K² term flipped it does not within
/// the budget (measured: 4.5e-6 after 40); and with L_M's sign flipped in the operator GMRES
/// converges to another answer, which the elimination sees. (A sign flip of the whole
/// preconditioner is no test: GMRES's Krylov spaces are the same for −P⁻¹, and flipping
/// P₀'s K part converged too, in 35 iterations.)
#[test]
fn gmres_matches_dense_elimination_and_needs_the_right_preconditioner() {
    let nside = 16;
    let s = box_scene(nside, &[]);
    let n = s.len();
    let (tau, kappa, m0, kbt) = (3.0, 2.0, 4.0, 0.21);
    // A smooth two-phase field for M (c from 0.02 to 0.98) and a perturbed one for D.
    let k = 2.0 * PI / nside as f64;
    let cm: Vec<f64> = s
        .positions
        .iter()
        .map(|p| 0.5 + 0.48 * (k * p[0]).sin() * (k * p[1]).cos())
        .collect();
    let x: Vec<f64> = cm
        .iter()
        .enumerate()
        .map(|(i, c)| c + 0.01 * (0.91 * i as f64).cos() * c * (1.0 - c))
        .collect();
    let m: Vec<f64> = cm.iter().map(|c| m0 * c * (1.0 - c)).collect();
    let d: Vec<f64> = x.iter().map(|c| kbt / (c * (1.0 - c))).collect();
    // Dense L from the CSR entries, L_M by the pair rule, J = I/τ − L_M (D − κ' L).
    let csr = s.laplacian.matrix();
    let mut lden = vec![0.0; n * n];
    for (i, row) in csr.row_iter().enumerate() {
        for (&j, &v) in row.col_indices().iter().zip(row.values()) {
            lden[i * n + j] = v;
        }
    }
    let mut lm = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            if i != j {
                let w = 0.5 * (m[i] + m[j]) * lden[i * n + j];
                lm[i * n + j] = w;
                lm[i * n + i] -= w;
            }
        }
    }
    let mut jac = vec![0.0; n * n];
    for i in 0..n {
        jac[i * n + i] = 1.0 / tau;
        for k in 0..n {
            let lik = lm[i * n + k];
            if lik == 0.0 {
                continue;
            }
            // (D − κ' L)_{kj}
            for j in 0..n {
                let b = if k == j { d[k] } else { 0.0 } - kappa * lden[k * n + j];
                jac[i * n + j] -= lik * b;
            }
        }
    }
    let rhs: Vec<f64> = (0..n).map(|i| (1.7 * i as f64).sin()).collect();
    let want = dense_solve(jac, rhs.clone());

    let mut op = MobilityLaplacian::new(&s.laplacian);
    let law = s.mobility_law;
    op.refresh(&cm, |c| law.at(c));
    let (mp, md) = (
        m.iter().sum::<f64>() / n as f64,
        m.iter().zip(&d).map(|(a, b)| a * b).sum::<f64>() / n as f64,
    );
    let solve = |(sa, sb, so): (f64, f64, f64)| {
        let mut fft = FftSolver::new(&s.laplacian, &s.stencil, [nside, nside], 1.0);
        fft.prepare(sa * tau * md, sb * tau * mp * kappa).unwrap();
        let (mut t1, mut t2) = (vec![0.0; n], vec![0.0; n]);
        let apply = |z: &[f64], out: &mut [f64]| {
            s.laplacian.apply(z, &mut t1);
            for i in 0..n {
                t2[i] = d[i] * z[i] - kappa * t1[i];
            }
            op.apply_serial(&t2, out);
            for i in 0..n {
                out[i] = z[i] / tau - so * out[i];
            }
            Ok(())
        };
        let precondition = |y: &[f64], out: &mut [f64]| {
            fft.solve(y, out)?;
            out.iter_mut().for_each(|o| *o *= tau);
            Ok(())
        };
        let mut g = Gmres::new(n, 40);
        let mut delta = vec![0.0; n];
        let st = g.solve(&s.volume, apply, precondition, &rhs, 1e-13, 40, &mut delta);
        (st, delta)
    };
    let scale = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let (st, got) = solve((1.0, 1.0, 1.0));
    let st = st.unwrap();
    let err = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        st.converged && err < 1e-10 * scale,
        "GMRES {st:?}: off the elimination by {err:e} of {scale:e}"
    );
    // The preconditioner with the sign of its κ' K² term flipped: not within the budget.
    let (st, got) = solve((1.0, -1.0, 1.0));
    let err = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        st.is_err() || err > 1e-10 * scale,
        "the wrong-sign preconditioner also reached {err:e} ({st:?})"
    );
    // The operator with L_M's sign flipped: GMRES converges, to another system's answer.
    let (_, got) = solve((1.0, 1.0, -1.0));
    let err = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err > 1e-3 * scale, "a sign error in J went unseen: {err:e}");
}

/// The columns of a run's timeseries.csv by name.
fn column(text: &str, name: &str) -> Vec<f64> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|&h| h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
        .collect()
}

/// kBT = 0.05 on 32 × 32 with M = 4 c(1−c) through the binary with the default scheme (`auto`,
/// which picks convex splitting, adaptive order 2, and says so): exit 0, the phases separate
/// (c_max > 0.99, c_min < 1e-3 by t = 100), c inside (0, 1) and the mass to 1e-12 in every row,
/// F non-increasing between rows, Newton and GMRES iterations reported.
#[test]
fn deep_quench_separates_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = sphch()
        .args(["run", "--out"])
        .arg(&out)
        .args([
            "--set",
            DEGENERATE,
            "--set",
            "model.kbt=0.05",
            "--set",
            "domain.particles=[32,32]",
            "--set",
            "time.t_end=100",
            "--set",
            "output.every=10",
            "--set",
            "output.vtk_times=[]",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}\n{err}", o.status);
    assert!(
        err.contains("picked \"convex_splitting\" (order 2)")
            && err.contains("variable mobility")
            && err.contains("GMRES"),
        "{err}"
    );
    let text = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let (t, e, m) = (
        column(&text, "t"),
        column(&text, "energy"),
        column(&text, "mass"),
    );
    let (lo, hi) = (column(&text, "c_min"), column(&text, "c_max"));
    let (newton, krylov) = (
        column(&text, "newton_iterations"),
        column(&text, "solver_iterations"),
    );
    assert_eq!(*t.last().unwrap(), 100.0);
    for i in 0..t.len() {
        assert!(
            lo[i] > 0.0 && hi[i] < 1.0,
            "row {i}: [{}, {}]",
            lo[i],
            hi[i]
        );
        assert!(
            ((m[i] - m[0]) / m[0]).abs() <= 1e-12,
            "row {i}: mass {}",
            m[i]
        );
        if i > 0 {
            assert!(e[i] <= e[i - 1], "row {i}: F {} → {}", e[i - 1], e[i]);
            assert!(newton[i] >= 1.0 && krylov[i] >= 1.0, "row {i}");
        }
    }
    let (l, h) = (*lo.last().unwrap(), *hi.last().unwrap());
    assert!(h > 0.99 && l < 1e-3, "not separated: c in [{l:e}, {h}]");
}

/// Free surfaces: a strip periodic along x (the Fourier-banded preconditioner) and a box free on
/// all sides (sparse direct), order 1 at Δt = 1: mass, positivity, F non-increasing; and on the
/// strip the banded and the direct preconditioner give the same field (the preconditioner
/// changes how GMRES gets there, not where Newton ends), to 1e-7.
#[test]
fn free_surface_scenes_run_with_the_banded_and_direct_preconditioners() {
    let run = |boundary: &str, solver: &str| {
        let s = scene(&[
            "time.scheme=convex_splitting",
            "domain.particles=[24,20]",
            boundary,
            solver,
            DEGENERATE,
            "initial.amplitude=0.05",
            "time.adaptive=false",
            "time.order=1",
            "time.dt=1.0",
            "time.t_end=60.0",
            "output.vtk_times=[]",
        ]);
        let st = convex(&s);
        let name = st.describe();
        drop(st);
        let r = run_checked(&s, 60.0, 10.0);
        assert!(
            r.worst_rise <= 1e-12,
            "{name}: F rose by {:e}",
            r.worst_rise
        );
        assert!(
            r.c_max - r.c_min > 0.3,
            "{name}: c in [{}, {}]",
            r.c_min,
            r.c_max
        );
        (name, r.c)
    };
    let strip = "domain.boundary=[\"periodic\",\"free_surface\"]";
    let (banded, a) = run(strip, "solver.kind=fourier_banded");
    assert!(banded.contains("fourier-banded"), "{banded}");
    let (direct, b) = run(strip, "solver.kind=direct");
    assert!(direct.contains("sparse-cholesky"), "{direct}");
    let diff = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(diff < 1e-7, "banded and direct differ by {diff:e}");
    let (boxed, _) = run(
        "domain.boundary=[\"free_surface\",\"free_surface\"]",
        "solver.kind=auto",
    );
    assert!(boxed.contains("sparse-cholesky"), "{boxed}");
}

/// A saved and restored stepper continues bitwise as the one that was never stopped (the
/// Newton–GMRES solver keeps nothing between steps but the history the state holds).
#[test]
fn restored_state_continues_bitwise() {
    for order in ["time.order=1", "time.order=2"] {
        let s = box_scene(24, &["time.adaptive=true", "time.t_end=40.0", order]);
        let mut c = s.initial_field().unwrap();
        let mut a = convex(&s);
        for _ in 0..30 {
            a.step(&mut c, 40.0).unwrap();
        }
        let state = a.save_state();
        let mut b = convex(&s);
        b.restore_state(&state, &c).unwrap();
        let mut c2 = c.clone();
        for _ in 0..10 {
            let ra = a.step(&mut c, 40.0).unwrap();
            let rb = b.step(&mut c2, 40.0).unwrap();
            assert_eq!(ra.dt, rb.dt);
            assert_eq!(ra.solver_iterations, rb.solver_iterations);
        }
        assert_eq!(c, c2, "{order}");
    }
}
