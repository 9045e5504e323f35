//! `sphch bench`: the hot kernels timed side by side in one process, as a Markdown report.

use crate::analysis::isosurface::{isosurface_area, isosurface_mesh};
use crate::config::{self, SceneConfig};
use crate::error::Result;
use crate::integrate::{explicit::Explicit, ternary::TernaryConvexSplitting, TimeStepper};
use crate::linsolve::{fourier_banded::FourierBanded, sparse::Direct, LinearSolver};
use crate::run::stepper;
use crate::scene::{Scene, TernaryScene};
use std::fmt::Write;
use std::time::Instant;

/// Median seconds per call of `f`, over batches of at least `budget / 5` seconds each.
pub(crate) fn time_it(budget: f64, mut f: impl FnMut()) -> f64 {
    f();
    let t0 = Instant::now();
    f();
    let once = t0.elapsed().as_secs_f64().max(1e-9);
    let reps = ((budget / 5.0) / once).ceil().max(1.0) as usize;
    let mut samples: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                f();
            }
            t.elapsed().as_secs_f64() / reps as f64
        })
        .collect();
    samples.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    samples[2]
}

fn scene(overrides: &[&str]) -> Result<Scene> {
    scene_from(config::VALIDATION_SCENE, overrides)
}

/// A scene from the text of a scene file and `key=value` overrides, as `sphch run --set` takes
/// them (also used by the criterion benchmarks in `benches/`).
pub fn scene_from(text: &str, overrides: &[&str]) -> Result<Scene> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let cfg: SceneConfig = config::parse(text, "bench", &o)?;
    Scene::build(cfg)
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cpu}, {} threads (rayon)", rayon::current_num_threads())
}

/// The report; `only_3d` times the 3D section alone.
pub fn run(quick: bool, only_3d: bool) -> Result<String> {
    let budget = if quick { 0.2 } else { 1.0 };
    let mut r = String::new();
    let _ = writeln!(
        r,
        "# sphch bench\n\nMachine: {}. Build: release. Each figure is the median of 5 batches.\n",
        machine()
    );
    if only_3d {
        three_d(&mut r, budget, quick)?;
        return Ok(r);
    }

    let _ = writeln!(r, "## Neighbour search + assembly (default kernel, support 3.1)\n\n| particles | time (s) | neighbour pairs | memory of lists + CSR (MB) |\n|---|---|---|---|");
    let sizes: &[usize] = if quick { &[100, 300] } else { &[100, 1000] };
    for &n in sizes {
        let t = Instant::now();
        let s = scene(&[&format!("domain.particles=[{n},{n}]")])?;
        let secs = t.elapsed().as_secs_f64();
        let pairs = s.laplacian.nnz() - s.len();
        let mb = (pairs as f64 * (4.0 + 24.0) + s.laplacian.nnz() as f64 * 16.0) / 1e6;
        let _ = writeln!(r, "| {n}×{n} | {secs:.3} | {pairs} | {mb:.0} |");
    }

    let _ = writeln!(r, "\n## Laplacian product, 100×100 periodic\n\n| kernel | path | time (µs) | nonzeros/s | vs serial CSR |\n|---|---|---|---|---|");
    for (label, key) in [
        ("support 3.1", "kernel.support_radius=3.1"),
        ("wide, support 9.3", "kernel.smoothing_length=3.1"),
    ] {
        let s = scene(&[key])?;
        let x: Vec<f64> = (0..s.len())
            .map(|i| ((i * 7919) % 1013) as f64 / 1013.0)
            .collect();
        let mut y = vec![0.0; s.len()];
        let nnz = s.laplacian.nnz() as f64;
        let serial = time_it(budget, || s.laplacian.apply_csr_serial(&x, &mut y));
        let csr = time_it(budget, || s.laplacian.apply_csr(&x, &mut y));
        let fast = time_it(budget, || s.laplacian.apply(&x, &mut y));
        for (path, t) in [
            ("serial CSR loop", serial),
            ("parallel CSR", csr),
            ("row stencils (x-periodic lattice)", fast),
        ] {
            let _ = writeln!(
                r,
                "| {label} | {path} | {:.1} | {:.2e} | {:.2}× |",
                t * 1e6,
                nnz / t,
                serial / t
            );
        }
    }

    let _ = writeln!(r, "\n## One step of the validation scene (100×100)\n\n| kernel | scheme | time per step (ms) |\n|---|---|---|");
    for (label, key) in [
        ("support 3.1", "kernel.support_radius=3.1"),
        ("wide, support 9.3", "kernel.smoothing_length=3.1"),
    ] {
        let s = scene(&[key])?;
        let c0 = s.initial_field()?;
        let mut c = c0.clone();
        let mut ex = Explicit::new(&s, 0.001);
        let t_ex = time_it(budget, || {
            ex.step(&mut c, 1e15).expect("explicit step");
        });
        let _ = writeln!(r, "| {label} | explicit Euler | {:.3} |", t_ex * 1e3);
        // Order 1 at a fixed dt = 1 is energy-stable, so it can be repeated from any state; an
        // adaptive SBDF2 step costs three such solves and two explicit parts.
        let imp = scene(&[
            key,
            "time.scheme=semi_implicit",
            "time.adaptive=false",
            "time.dt=1.0",
            "time.order=1",
        ])?;
        let mut c = c0.clone();
        let mut si = stepper(&imp, &c)?;
        let t_si = time_it(budget, || {
            si.step(&mut c, 1e15).expect("semi-implicit step");
        });
        let _ = writeln!(
            r,
            "| {label} | semi-implicit order 1, FFT solve, fixed dt = 1 | {:.3} |",
            t_si * 1e3
        );
    }
    membrane(&mut r, budget, quick)?;
    three_d(&mut r, budget, quick)?;
    beyond_the_paper(&mut r, quick)?;
    ternary(&mut r, quick)?;
    Ok(r)
}

/// 3D periodic lattices (the validation physics, 122 neighbours): building the scene, the
/// Laplacian product (layer stencils; the CSR matrix beside it where it fits), one explicit step
/// and one order-1 SBDF2 step with the FFT solve, per particle so the growth with size shows;
/// and the explicit step and the FFT solve on one worker against two.
fn three_d(r: &mut String, budget: f64, quick: bool) -> Result<()> {
    let _ = writeln!(r, "\n## 3D periodic lattices (validation physics, support 3.1, 122 neighbours)\n\n| particles | build (s) | L product, layer stencils (ms) | L product, CSR (ms) | explicit step (ms) | SBDF2 order-1 step, FFT (ms) | SBDF2 step per particle (ns) |\n|---|---|---|---|---|---|---|");
    let sizes: &[usize] = if quick { &[16, 32] } else { &[32, 64, 128] };
    let periodic = "domain.boundary=[\"periodic\",\"periodic\",\"periodic\"]";
    let fixed = [
        "time.scheme=semi_implicit",
        "time.adaptive=false",
        "time.dt=1.0",
        "time.order=1",
    ];
    for &n in sizes {
        let particles = format!("domain.particles=[{n},{n},{n}]");
        let mut keys = vec![particles.as_str(), periodic];
        keys.extend(fixed);
        let t0 = Instant::now();
        let s = scene(&keys)?;
        let build = t0.elapsed().as_secs_f64();
        let c0 = s.initial_field()?;
        let mut y = vec![0.0; s.len()];
        let layers = time_it(budget, || s.laplacian.apply(&c0, &mut y));
        // The matrix of 128³ would take 4 GB: timed where it fits in a few hundred MB.
        let csr = if n <= 64 {
            let t = time_it(budget, || s.laplacian.apply_csr(&c0, &mut y));
            format!("{:.2}", t * 1e3)
        } else {
            "not built".into()
        };
        let mut c = c0.clone();
        let mut ex = Explicit::new(&s, 0.001);
        let t_ex = time_it(budget, || {
            ex.step(&mut c, 1e15).expect("explicit step");
        });
        let mut c = c0.clone();
        let mut si = stepper(&s, &c)?;
        let t_si = time_it(budget, || {
            si.step(&mut c, 1e15).expect("semi-implicit step");
        });
        let _ = writeln!(
            r,
            "| {n}³ | {build:.2} | {:.2} | {csr} | {:.2} | {:.2} | {:.0} |",
            layers * 1e3,
            t_ex * 1e3,
            t_si * 1e3,
            t_si * 1e9 / s.len() as f64
        );
    }
    let n = if quick { 32 } else { 64 };
    let _ = writeln!(r, "\nOne worker against two at {n}³ (rayon pools of 1 and 2 threads, same process):\n\n| kernel | 1 thread (ms) | 2 threads (ms) | speed-up |\n|---|---|---|---|");
    let particles = format!("domain.particles=[{n},{n},{n}]");
    let s = scene(&[particles.as_str(), periodic])?;
    let c0 = s.initial_field()?;
    let mut solver = crate::linsolve::fft::FftSolver::lattice(
        &s.laplacian,
        &s.stencil,
        &s.lattice.counts,
        s.lattice.spacing,
    );
    solver
        .prepare(10.5, 2.0)
        .map_err(|e| crate::error::Error::Output(e.to_string()))?;
    let mut x = vec![0.0; s.len()];
    let mut kernels: Vec<(&str, [f64; 2])> = Vec::new();
    let mut timed = |label, f: &mut (dyn FnMut() + Send)| -> Result<()> {
        let mut t = [0.0; 2];
        for (k, threads) in [1, 2].into_iter().enumerate() {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| crate::error::Error::Output(e.to_string()))?;
            t[k] = pool.install(|| time_it(budget, &mut *f));
        }
        kernels.push((label, t));
        Ok(())
    };
    let mut c = c0.clone();
    let mut ex = Explicit::new(&s, 0.001);
    timed("explicit step", &mut || {
        ex.step(&mut c, 1e15).expect("explicit step");
    })?;
    timed("FFT solve", &mut || {
        solver.solve(&c0, &mut x).expect("FFT solve");
    })?;
    // The noisy initial field has no c = 0.5 surface, so its area would time the early exit
    // only: a bicontinuous gyroid at the spinodal scale (period 16 spacings) stands for a
    // separating pattern.
    let gyroid = gyroid_field(n, 16.0);
    let (counts, periodic) = ([n; 3], [true; 3]);
    timed("isosurface area (gyroid)", &mut || {
        std::hint::black_box(isosurface_area(&gyroid, counts, 1.0, periodic, 0.5));
    })?;
    timed("isosurface mesh (gyroid)", &mut || {
        std::hint::black_box(isosurface_mesh(&gyroid, counts, 1.0, periodic, 0.5));
    })?;
    for (label, [one, two]) in kernels {
        let _ = writeln!(
            r,
            "| {label} | {:.2} | {:.2} | {:.2}× |",
            one * 1e3,
            two * 1e3,
            one / two
        );
    }
    Ok(())
}

/// `0.5 + 0.3 (sin x cos y + sin y cos z + sin z cos x)` with period `period` spacings at the
/// particles of an `n³` lattice (index `i + n·(j + n·k)`).
fn gyroid_field(n: usize, period: f64) -> Vec<f64> {
    let w = 2.0 * std::f64::consts::PI / period;
    (0..n * n * n)
        .map(|p| {
            let [x, y, z] = [p % n, (p / n) % n, p / (n * n)].map(|i| (i as f64 + 0.5) * w);
            0.5 + 0.3 * (x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos())
        })
        .collect()
}

/// Seconds and steps of a run of `s` to its t_end with the stepper it asks for (no output).
fn run_to_end(s: &Scene) -> Result<(f64, u64)> {
    let t_end = s.config.time.t_end;
    let mut c = s.initial_field()?;
    let t0 = Instant::now();
    let mut st = stepper(s, &c)?;
    while st.time() < t_end {
        st.step(&mut c, t_end)?;
    }
    Ok((t0.elapsed().as_secs_f64(), st.steps()))
}

/// Logarithmic free energies beyond the paper's kBT = 0.21: the default scheme (auto) beside
/// the implicit scheme it did not pick, in one process.
fn beyond_the_paper(r: &mut String, quick: bool) -> Result<()> {
    let _ = writeln!(r, "\n## Beyond the paper: the default against the other implicit scheme (100×100, no output)\n\n| case | t_end | default picks | default (s) | steps | other (s) | steps | other / default |\n|---|---|---|---|---|---|---|---|");
    let flory_huggins = config::VALIDATION_SCENE
        .replace(
            "free_energy = \"regular_solution\"",
            "free_energy = \"flory_huggins\"",
        )
        .replace("omega = 1.0", "n1 = 100.0\nn2 = 1.0\nchi = 0.8")
        .replace("kbt = 0.21", "kbt = 1.0")
        .replace("c0 = 0.4", "c0 = 0.2");
    let cases: [(&str, &str, &str, f64); 3] = [
        (
            "regular solution, kBT = 0.21",
            config::VALIDATION_SCENE,
            "model.kbt=0.21",
            if quick { 20.0 } else { 200.0 },
        ),
        (
            "Flory–Huggins N = 100, χ = 0.8, c0 = 0.2",
            &flory_huggins,
            "model.kbt=1.0",
            if quick { 50.0 } else { 1000.0 },
        ),
        (
            "regular solution, kBT = 0.05 (through separation)",
            config::VALIDATION_SCENE,
            "model.kbt=0.05",
            if quick { 5.0 } else { 25.0 },
        ),
    ];
    for (label, text, kbt, t_end) in cases {
        let end = format!("time.t_end={t_end}");
        let sets = [kbt, end.as_str(), "output.vtk_times=[]"];
        let default = scene_from(text, &sets)?;
        let (picked, other) = match crate::integrate::auto::for_scene(&default.config) {
            Some((choice, _)) if choice.name() == "convex_splitting" => {
                ("convex splitting", "time.scheme=semi_implicit")
            }
            _ => ("SBDF2", "time.scheme=convex_splitting"),
        };
        let (t_default, n_default) = run_to_end(&default)?;
        let other = scene_from(text, &[kbt, end.as_str(), "output.vtk_times=[]", other])
            .and_then(|s| run_to_end(&s));
        let other = match other {
            Ok((t, n)) => format!("{t:.1} | {n} | {:.1}×", t / t_default),
            // The reason up to its first clause: the stabilised scheme refuses a freezing quench
            // and can fail where the default does not.
            Err(e) => {
                let what = match e {
                    crate::error::Error::BadInput(_) => "refused",
                    crate::error::Error::Numerical { .. } => "failed",
                    _ => return Err(e),
                };
                let e = e.to_string();
                let reason = e.split(';').next().unwrap_or(&e).replace('|', "/");
                format!("{what}: {reason} | – | –")
            }
        };
        let _ = writeln!(
            r,
            "| {label} | {t_end} | {picked} | {t_default:.1} | {n_default} | {other} |"
        );
    }
    Ok(())
}

/// The ternary scene (`configs/ternary-periodic.toml`) to its t_end with the two-field convex
/// splitting: time, steps and the iterations per step.
fn ternary(r: &mut String, quick: bool) -> Result<()> {
    let end = if quick {
        "time.t_end=200"
    } else {
        "time.t_end=2000"
    };
    let sets = [end.to_string(), "output.vtk_times=[]".to_string()];
    let cfg = config::parse(config::TERNARY_SCENE, "ternary-periodic", &sets)?;
    let t_end = cfg.time.t_end;
    let s = TernaryScene::build(cfg)?;
    let mut phi = s.initial_field()?;
    let t0 = Instant::now();
    let mut st = TernaryConvexSplitting::for_scene(&s, &s.config.time.scheme, &s.config.solver)?;
    let (mut newton, mut krylov) = (0, 0);
    while st.time() < t_end {
        let rep = st.step(&mut phi, t_end)?;
        newton += rep.newton_iterations;
        krylov += rep.solver_iterations;
    }
    let secs = t0.elapsed().as_secs_f64();
    let steps = st.steps() as f64;
    let _ = writeln!(
        r,
        "\n## Ternary (100×100 periodic, two-field convex splitting, no output)\n\n| t_end | time (s) | steps | Newton per step | GMRES per Newton |\n|---|---|---|---|---|\n| {t_end} | {secs:.1} | {steps} | {:.1} | {:.1} |",
        newton as f64 / steps,
        krylov as f64 / newton.max(1) as f64
    );
    Ok(())
}

/// The membrane scene (150×300, periodic in x, free surfaces in y): the two exact solvers for
/// its implicit systems, and the run to t = 200 against the paper's explicit step.
fn membrane(r: &mut String, budget: f64, quick: bool) -> Result<()> {
    let s = scene_from(config::MEMBRANE_SCENE, &[])?;
    let n = s.len();
    let _ = writeln!(r, "\n## Membrane scene (150×300, periodic x, free surfaces y)\n\n| solver | factorise (ms) | solve (ms) |\n|---|---|---|");
    let rhs: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 1013) as f64 / 1013.0)
        .collect();
    let mut x = vec![0.0; n];
    // Fresh (a, b) on every call, so no cached factorisation is reused.
    let mut k = 0.0;
    let mut fresh = || {
        k += 1.0;
        (0.1 * 27.5 * (1.0 + 1e-3 * k), 0.1 * 2.0)
    };
    let mut fb = FourierBanded::new(&s.laplacian, [150, 300], 0)
        .map_err(|e| crate::error::Error::Output(e.to_string()))?;
    let t_fb_prep = time_it(budget, || {
        let (a, b) = fresh();
        fb.prepare(a, b).expect("factorises");
    });
    let t_fb_solve = time_it(budget, || {
        fb.solve(&rhs, &mut x).expect("solves");
    });
    let _ = writeln!(
        r,
        "| Fourier along x, banded Cholesky across y | {:.2} | {:.2} |",
        t_fb_prep * 1e3,
        t_fb_solve * 1e3
    );
    let mut direct = Direct::new(s.laplacian.matrix())
        .map_err(|e| crate::error::Error::Output(e.to_string()))?;
    let t0 = Instant::now();
    let (a, b) = fresh();
    direct.prepare(a, b).expect("factorises");
    let t_d_prep = t0.elapsed().as_secs_f64();
    let t_d_solve = time_it(budget, || {
        direct.solve(&rhs, &mut x).expect("solves");
    });
    let _ = writeln!(
        r,
        "| faer sparse Cholesky (symbolic once; one numeric factorisation timed) | {:.1} | {:.2} |",
        t_d_prep * 1e3,
        t_d_solve * 1e3
    );
    drop(direct);

    let t_end = if quick { 20.0 } else { 200.0 };
    let mut c = s.initial_field()?;
    let t0 = Instant::now();
    let mut si = stepper(&s, &c)?;
    while si.time() < t_end {
        si.step(&mut c, t_end)?;
    }
    let t_si = t0.elapsed().as_secs_f64();
    let ex_steps = if quick { 200 } else { 2000 };
    let mut c = s.initial_field()?;
    let mut ex = Explicit::new(&s, 1e-3);
    let t0 = Instant::now();
    for _ in 0..ex_steps {
        ex.step(&mut c, 1e15)?;
    }
    let per_step = t0.elapsed().as_secs_f64() / ex_steps as f64;
    let t_ex = per_step * t_end / 1e-3;
    let _ = writeln!(
        r,
        "\n| run to t = {t_end} | wall time (s) | steps |\n|---|---|---|"
    );
    let _ = writeln!(
        r,
        "| adaptive SBDF2, tol 5e-6, Fourier-banded solver (no output) | {t_si:.1} | {} |",
        si.steps()
    );
    let _ = writeln!(r, "| explicit Euler, dt = 0.001 ({ex_steps} steps timed, {:.3} ms each) | {t_ex:.0} (extrapolated) | {:.0} |", per_step * 1e3, t_end / 1e-3);
    let _ = writeln!(
        r,
        "\nSpeed-up of the adaptive scheme over the paper's explicit step: {:.0}×.",
        t_ex / t_si
    );
    Ok(())
}
