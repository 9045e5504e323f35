//! `sphch accuracy`: the work-precision study. Every scheme runs the same scene from the same
//! initial field; its pattern c(T) and free energy F(t) are compared with the explicit Δt = 0.001
//! reference of the paper: explicit Euler, the stabilised semi-implicit schemes and convex
//! splitting, at fixed steps and adaptive.

use crate::analysis::difference::{energy_error, pattern_error};
use crate::config::{self, SceneConfig};
use crate::diagnostics;
use crate::error::{Error, Result};
use crate::run::stepper;
use crate::scene::Scene;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// What a run produced at the comparison times.
pub struct Trajectory {
    /// (t, F(t)) at every output time.
    pub energy: Vec<(f64, f64)>,
    /// c at each of the requested times.
    pub fields: Vec<Vec<f64>>,
    pub wall_s: f64,
    /// CPU time of the process (all threads) over the same span: on a shared machine the wall
    /// time counts the other jobs too, this does not.
    pub cpu_s: f64,
    pub steps: u64,
    pub rejected: u64,
}

/// CPU time of this process summed over its threads (Linux: `/proc/self/task/*/schedstat`, in
/// nanoseconds); NaN where that is not available. The rayon pool's threads live as long as the
/// process, so differences between two readings are the CPU time spent between them.
pub(crate) fn cpu_seconds() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    let mut ns = 0u64;
    let mut read_any = false;
    for task in tasks.flatten() {
        // A thread that exits between the listing and the read (a finished test, a worker of
        // a pool torn down) has no CPU time left to count: skip it rather than give up.
        let Ok(text) = std::fs::read_to_string(task.path().join("schedstat")) else {
            continue;
        };
        read_any = true;
        match text
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<u64>().ok())
        {
            Some(v) => ns += v,
            None => return f64::NAN,
        }
    }
    if read_any {
        ns as f64 * 1e-9
    } else {
        f64::NAN
    }
}

/// Run `cfg` in memory: F every `output.every`, c at `times` (each a multiple of output.every).
pub(crate) fn simulate(cfg: SceneConfig, times: &[f64]) -> Result<Trajectory> {
    let scene = Scene::build(cfg)?;
    let mut c = scene.initial_field()?;
    let start = Instant::now();
    let cpu_start = cpu_seconds();
    let mut st = stepper(&scene, &c)?;
    let every = scene.config.output.every;
    let t_end = scene.config.time.t_end;
    let mut lc = vec![0.0; c.len()];
    let mut out = Trajectory {
        energy: vec![(0.0, diagnostics::energy(&scene, &c, &mut lc))],
        fields: vec![],
        wall_s: 0.0,
        cpu_s: 0.0,
        steps: 0,
        rejected: 0,
    };
    // Diagnostics are not the scheme's cost.
    let (mut diagnostics_s, mut diagnostics_cpu_s) = (0.0, 0.0);
    let n = (t_end / every).round() as u64;
    for k in 1..=n {
        let t_out = if k == n { t_end } else { k as f64 * every };
        while st.time() < t_out - 1e-9 * t_out.max(1.0) {
            out.rejected += st.step(&mut c, t_out)?.rejected;
        }
        let before = start.elapsed().as_secs_f64();
        let cpu_before = cpu_seconds();
        out.energy
            .push((t_out, diagnostics::energy(&scene, &c, &mut lc)));
        if times.iter().any(|&t| (t - t_out).abs() < 1e-9 * t.max(1.0)) {
            out.fields.push(c.clone());
        }
        diagnostics_s += start.elapsed().as_secs_f64() - before;
        diagnostics_cpu_s += cpu_seconds() - cpu_before;
    }
    out.wall_s = start.elapsed().as_secs_f64() - diagnostics_s;
    out.cpu_s = cpu_seconds() - cpu_start - diagnostics_cpu_s;
    out.steps = st.steps();
    Ok(out)
}

/// One run of the study.
pub struct Entry {
    pub kernel: &'static str,
    pub method: String,
    pub parameter: f64,
    pub order: u8,
    /// Pattern error against the explicit Δt = 0.001 reference at each comparison time.
    pub errors: Vec<f64>,
    /// The same against the Richardson extrapolation 2 c(0.001) − c(0.002) of the explicit runs,
    /// which removes the reference's own first-order error (about 5.6e-4 at T = 50).
    pub extrapolated_errors: Vec<f64>,
    pub energy_error: f64,
    pub wall_s: f64,
    /// See [`Trajectory::cpu_s`].
    pub cpu_s: f64,
    pub steps: u64,
}

/// Explicit steps after the 0.002 of the extrapolation, up to the stability limit (0.0197 for the
/// default kernel, 0.229 for the wide one): each divides the output interval of 10, as the
/// explicit scheme requires.
const EXPLICIT_DTS: [f64; 6] = [0.004, 0.008, 0.016, 0.04, 0.08, 0.2];
/// Fixed steps of the implicit schemes: each divides the output interval of 10, so no step is
/// shortened to land on an output time.
const IMPLICIT_DTS: [f64; 10] = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0];
/// The fixed steps the stabilised schemes had before convex splitting joined (kept as they were).
const STABILISED_DTS: [f64; 4] = [0.01, 0.1, 1.0, 10.0];

/// The study on the validation scene for both kernel readings, written to `dir`.
/// `quick`: only T = 50 and fewer runs (minutes instead of an hour).
/// `default_kernel_only`: skip the wide reading (23 of the 35 minutes the study took on the
/// shared 2-core machine; its explicit reference alone takes 4–5).
/// `log` hears which run starts.
pub fn study(
    dir: &Path,
    quick: bool,
    default_kernel_only: bool,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<Entry>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let t_end = if quick { 50.0 } else { 200.0 };
    let times: Vec<f64> = if quick { vec![50.0] } else { vec![50.0, 200.0] };
    let mut entries = Vec::new();
    let kernels = [
        ("support 3.1", "kernel.support_radius=3.1"),
        ("wide (h = 3.1)", "kernel.smoothing_length=3.1"),
    ];
    for (kernel, key) in kernels
        .into_iter()
        .take(if default_kernel_only { 1 } else { 2 })
    {
        let base = [
            key.to_string(),
            format!("time.t_end={t_end}"),
            "output.every=10.0".into(),
            "output.vtk_times=[]".into(),
        ];
        let with = |extra: &[String]| -> Result<SceneConfig> {
            let o: Vec<String> = base.iter().chain(extra).cloned().collect();
            config::parse(config::VALIDATION_SCENE, "validation", &o)
        };
        let explicit = |dt: f64| {
            vec![
                "time.scheme=explicit".into(),
                "time.adaptive=false".into(),
                format!("time.dt={dt}"),
            ]
        };
        let fixed = |scheme: &str, dt: f64, order: u8| {
            vec![
                format!("time.scheme={scheme}"),
                "time.adaptive=false".into(),
                format!("time.dt={dt}"),
                format!("time.order={order}"),
            ]
        };
        let adaptive = |scheme: &str, tol: f64| {
            vec![
                format!("time.scheme={scheme}"),
                "time.adaptive=true".into(),
                format!("time.tol={tol}"),
                "time.order=2".into(),
            ]
        };
        log(&format!("{kernel}: reference, explicit dt = 0.001"));
        let reference = simulate(with(&explicit(0.001))?, &times)?;
        // Explicit Euler at twice the reference step: a row of the study, and with the reference
        // the Richardson extrapolation that the orders of the second-order schemes are read from.
        log(&format!("{kernel}: explicit 0.002 (order 1)"));
        let coarse = simulate(with(&explicit(0.002))?, &times)?;
        let extrapolated: Vec<Vec<f64>> = reference
            .fields
            .iter()
            .zip(&coarse.fields)
            .map(|(r, c)| r.iter().zip(c).map(|(r, c)| 2.0 * r - c).collect())
            .collect();
        let entry = |method: &str, parameter: f64, order: u8, tr: &Trajectory| Entry {
            kernel,
            method: method.into(),
            parameter,
            order,
            errors: errors_against(&tr.fields, &reference.fields),
            extrapolated_errors: errors_against(&tr.fields, &extrapolated),
            energy_error: energy_error(&tr.energy, &reference.energy),
            wall_s: tr.wall_s,
            cpu_s: tr.cpu_s,
            steps: tr.steps,
        };
        entries.push(entry("explicit", 0.002, 1, &coarse));

        let limit = crate::stability::explicit_limit(&Scene::build(with(&explicit(0.001))?)?);
        let mut runs: Vec<(String, f64, u8, Vec<String>)> = Vec::new();
        for dt in EXPLICIT_DTS {
            if dt < limit && !(quick && dt > 0.01) {
                runs.push(("explicit".into(), dt, 1, explicit(dt)));
            }
        }
        for order in [1u8, 2] {
            for dt in STABILISED_DTS {
                let extra = fixed("semi_implicit", dt, order);
                runs.push(("semi-implicit fixed".into(), dt, order, extra));
            }
        }
        for tol in [1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
            let extra = adaptive("semi_implicit", tol);
            runs.push(("semi-implicit adaptive".into(), tol, 2, extra));
        }
        // Convex splitting: no stabilisation, so its own error shows at every step.
        let (cs_dts, cs_tols): (&[f64], &[f64]) = if quick {
            (&[0.5], &[1e-4])
        } else {
            (&IMPLICIT_DTS, &[1e-3, 1e-4, 1e-5, 1e-6])
        };
        for order in [1u8, 2] {
            for &dt in cs_dts {
                if quick && order == 1 {
                    continue;
                }
                let extra = fixed("convex_splitting", dt, order);
                runs.push(("convex splitting fixed".into(), dt, order, extra));
            }
        }
        for &tol in cs_tols {
            let extra = adaptive("convex_splitting", tol);
            runs.push(("convex splitting adaptive".into(), tol, 2, extra));
        }
        for (method, parameter, order, extra) in runs {
            log(&format!("{kernel}: {method} {parameter} (order {order})"));
            let e = match simulate(with(&extra)?, &times) {
                Ok(tr) => entry(&method, parameter, order, &tr),
                // A scheme that breaks down is part of the result, not a failure of the study.
                Err(Error::Numerical { .. }) => Entry {
                    kernel,
                    method,
                    parameter,
                    order,
                    errors: vec![f64::NAN; times.len()],
                    extrapolated_errors: vec![f64::NAN; times.len()],
                    energy_error: f64::NAN,
                    wall_s: f64::NAN,
                    cpu_s: f64::NAN,
                    steps: 0,
                },
                Err(e) => return Err(e),
            };
            entries.push(e);
        }
        entries.push(Entry {
            kernel,
            method: "explicit (reference)".into(),
            parameter: 0.001,
            order: 1,
            errors: vec![0.0; times.len()],
            // The reference's own error, as far as the extrapolation sees it.
            extrapolated_errors: errors_against(&reference.fields, &extrapolated),
            energy_error: 0.0,
            wall_s: reference.wall_s,
            cpu_s: reference.cpu_s,
            steps: reference.steps,
        });
        // Written after each kernel, so the first half survives if the second is stopped.
        write_csv(dir, &entries, &times)?;
    }
    Ok(entries)
}

fn errors_against(fields: &[Vec<f64>], references: &[Vec<f64>]) -> Vec<f64> {
    fields
        .iter()
        .zip(references)
        .map(|(c, r)| pattern_error(c, r))
        .collect()
}

fn write_csv(dir: &Path, entries: &[Entry], times: &[f64]) -> Result<()> {
    let mut s = String::from("kernel,method,parameter,order");
    for t in times {
        let _ = write!(s, ",error_c_t{t}");
    }
    for t in times {
        let _ = write!(s, ",extrapolated_error_c_t{t}");
    }
    s.push_str(",energy_error,wall_s,cpu_s,steps\n");
    for e in entries {
        let _ = write!(s, "{},{},{},{}", e.kernel, e.method, e.parameter, e.order);
        for v in e.errors.iter().chain(&e.extrapolated_errors) {
            let _ = write!(s, ",{v:e}");
        }
        let _ = writeln!(
            s,
            ",{:e},{},{},{}",
            e.energy_error, e.wall_s, e.cpu_s, e.steps
        );
    }
    crate::io::write_atomic(&dir.join("accuracy.csv"), s.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::cpu_seconds;

    #[test]
    fn cpu_time_advances_with_work() {
        let start = cpu_seconds();
        if start.is_nan() {
            return; // not Linux
        }
        let wall = std::time::Instant::now();
        let mut x = 1.0f64;
        while cpu_seconds() - start < 0.05 {
            for _ in 0..10_000 {
                x = std::hint::black_box(x * 1.000_000_1);
            }
            assert!(
                wall.elapsed().as_secs_f64() < 30.0,
                "0.05 s of CPU time not seen in 30 s"
            );
        }
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get()) as f64;
        assert!(cpu_seconds() - start < 0.05 + wall.elapsed().as_secs_f64() * cores + 0.1);
    }

    /// Threads that exit while the task list is read must not turn the reading into NaN (the
    /// cause of a failed CI run: other tests' threads come and go in the same process).
    #[test]
    fn exiting_threads_do_not_spoil_the_reading() {
        if cpu_seconds().is_nan() {
            return; // not Linux
        }
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let churn = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    std::thread::spawn(|| std::hint::black_box(1 + 1))
                        .join()
                        .unwrap();
                }
            })
        };
        let readings: Vec<f64> = (0..2000).map(|_| cpu_seconds()).collect();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        churn.join().unwrap();
        assert!(readings.iter().all(|v| v.is_finite()));
    }
}
