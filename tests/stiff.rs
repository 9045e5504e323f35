//! Stiff and extreme cases through the binary, as a user meets them: what `time.scheme = "auto"`
//! (the default) picks and says, deep quenches with the default scheme, a resumed auto run, and
//! convex splitting at fixed steps from 1 to 1000. Every check reads the run's `timeseries.csv`.
//! The measured runs behind the choices are in `results/stiff/README.md`.

mod common;
use common::sphch;
use sphch::model::{PhaseDiagram, RegularSolution};
use std::path::Path;
use std::process::Output;

fn run(out: &Path, sets: &[&str]) -> Output {
    let mut cmd = sphch();
    cmd.args(["run", "--out"]).arg(out);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.output().unwrap()
}

fn ok(o: &Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{what}: {:?}\n{err}", o.status);
    err
}

/// The columns of timeseries.csv that the checks use.
struct Series {
    t: Vec<f64>,
    energy: Vec<f64>,
    mass: Vec<f64>,
    c_min: Vec<f64>,
    c_max: Vec<f64>,
    /// Every column but wall_s, as written: for bitwise comparisons.
    text: Vec<String>,
}

fn series(dir: &Path) -> Series {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|&h| h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let get = |name: &str| -> Vec<f64> {
        let i = col(name);
        rows.iter().map(|r| r[i].parse().unwrap()).collect()
    };
    let wall = col("wall_s");
    Series {
        t: get("t"),
        energy: get("energy"),
        mass: get("mass"),
        c_min: get("c_min"),
        c_max: get("c_max"),
        text: rows
            .iter()
            .map(|r| {
                r.iter()
                    .enumerate()
                    .filter(|(i, _)| *i != wall)
                    .map(|(_, v)| *v)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect(),
    }
}

impl Series {
    /// c strictly inside (0, 1) in every row and the mass to 1e-12 relative.
    fn assert_positive_and_conservative(&self, what: &str) {
        for i in 0..self.t.len() {
            assert!(
                self.c_min[i] > 0.0 && self.c_max[i] < 1.0,
                "{what}: c in [{:e}, {}] at t = {}",
                self.c_min[i],
                self.c_max[i],
                self.t[i]
            );
            let drift = (self.mass[i] - self.mass[0]) / self.mass[0];
            assert!(
                drift.abs() <= 1e-12,
                "{what}: mass drift {drift:e} at t = {}",
                self.t[i]
            );
        }
    }

    /// The largest relative rise of F from one row to the next, and the time it ends at.
    fn worst_rise(&self, from_row: usize) -> (f64, f64) {
        self.energy
            .windows(2)
            .enumerate()
            .skip(from_row)
            .map(|(i, w)| ((w[1] - w[0]) / w[0].abs(), self.t[i + 1]))
            .fold(
                (f64::NEG_INFINITY, f64::NAN),
                |a, b| if b.0 > a.0 { b } else { a },
            )
    }
}

fn binodal(kbt: f64) -> f64 {
    PhaseDiagram::of(&RegularSolution { omega: 1.0, kbt })
        .unwrap()
        .binodal
        .0
}

/// `sphch check` says what auto picks; the unit tests in `integrate::auto` hold the rule itself.
#[test]
fn check_says_what_auto_picks() {
    let fh = [
        "model.free_energy=flory_huggins",
        "model.n1=100",
        "model.n2=1",
        "model.kbt=1",
        "model.chi=0.8",
        "initial.c0=0.2",
    ];
    let dw = [
        "model.free_energy=double_well",
        "model.rho_s=5",
        "model.c_alpha=0.3",
        "model.c_beta=0.7",
    ];
    let cases: [(&[&str], &str); 8] = [
        (&["model.kbt=0.21"], "picks \"semi_implicit\""),
        (&["model.kbt=0.15"], "picks \"semi_implicit\""),
        (&["model.kbt=0.12"], "picks \"convex_splitting\""),
        (&["model.kbt=0.1"], "picks \"convex_splitting\""),
        (&["model.kbt=0.05"], "picks \"convex_splitting\""),
        (&fh, "picks \"convex_splitting\""),
        (&dw, "picks \"semi_implicit\""),
        (
            &["model.kbt=0.1", "time.scheme=semi_implicit"],
            "would pick \"convex_splitting\"",
        ),
    ];
    for (sets, want) in cases {
        let mut cmd = sphch();
        cmd.arg("check");
        for s in ["domain.particles=[32,32]"].iter().chain(sets) {
            cmd.args(["--set", s]);
        }
        let o = cmd.output().unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{sets:?}: {:?}", o.status);
        let line = out.lines().find(|l| l.starts_with("scheme:")).unwrap();
        assert!(line.contains(want), "{sets:?}: {line}");
    }
}

/// The run prints what auto picked, records it in config.toml as a comment above
/// `scheme = "auto"`, and running that config.toml again reproduces the time series bitwise.
#[test]
fn an_auto_run_says_what_it_picked_and_its_record_reruns_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let sets = [
        "domain.particles=[32,32]",
        "time.t_end=20",
        "output.every=5",
        "output.vtk_times=[]",
    ];
    let err = ok(&run(&a, &sets), "auto at kBT = 0.21");
    assert!(
        err.lines().any(|l| l
            .starts_with("sphch: note: time.scheme = \"auto\" picked \"semi_implicit\" (SBDF2)")),
        "{err}"
    );
    let config = std::fs::read_to_string(a.join("config.toml")).unwrap();
    assert!(
        config.starts_with("# time.scheme = \"auto\" picked \"semi_implicit\""),
        "{config}"
    );
    assert!(config.contains("scheme = \"auto\""), "{config}");
    let again = sphch()
        .args(["run", "--quiet", "--out"])
        .arg(&b)
        .arg(a.join("config.toml"))
        .output()
        .unwrap();
    ok(&again, "rerun of the recorded config.toml");
    assert_eq!(series(&a).text, series(&b).text);
}

/// With the default scheme, deep quenches on a 32 × 32 box: exit 0, c strictly inside (0, 1) in
/// every row, mass to 1e-12, F non-increasing between rows, and separated phases at the end
/// (c_max > 0.99, c_min < max(2 c_binodal, 1e-3)). The box holds 3.2 of the fastest-growing
/// wavelengths (10.0 at kBT = 0.12, 9.7 at 0.1, from the operator's symbol in `sphch check`), and
/// its modes n = 3, 4 (wavelengths 10.7, 8.0) lie near the peak of the growing band (6.9 and up).
/// The ends are measured: at kBT = 0.12 c spans [0.067, 0.83] at t = 30 and
/// [2.5e-4, 0.99992] at t = 40; at kBT = 0.1, [1.8e-4, 0.99997] at t = 30.
#[test]
fn deep_quenches_with_the_default_scheme_separate() {
    for (kbt, t_end) in [(0.12, 40.0), (0.1, 30.0)] {
        let dir = tempfile::tempdir().unwrap();
        let kbt_key = format!("model.kbt={kbt}");
        let t_key = format!("time.t_end={t_end}");
        let what = format!("auto at kBT = {kbt}");
        let err = ok(
            &run(
                dir.path(),
                &[
                    "domain.particles=[32,32]",
                    &kbt_key,
                    &t_key,
                    "output.every=5",
                    "output.vtk_times=[]",
                ],
            ),
            &what,
        );
        assert!(err.contains("picked \"convex_splitting\""), "{err}");
        let s = series(dir.path());
        assert_eq!(s.t.last(), Some(&t_end));
        s.assert_positive_and_conservative(&what);
        let (rise, at) = s.worst_rise(0);
        assert!(
            rise <= 0.0,
            "{what}: F rose by {rise:e} (relative) at t = {at}"
        );
        let (lo, hi) = (*s.c_min.last().unwrap(), *s.c_max.last().unwrap());
        let b = binodal(kbt);
        assert!(
            hi > 0.99 && lo < (2.0 * b).max(1e-3),
            "{what}: not separated, c in [{lo:e}, {hi}], binodal {b:e}"
        );
    }
}

/// A resumed auto run picks what the run picked (the choice depends on the scene alone): run to
/// T, run to T/2 and `resume --t-end T`, the same rows, for a scene where auto picks convex
/// splitting. (The SBDF2 pick is covered by `tests/resume.rs`, whose default scheme is auto.)
#[test]
fn a_resumed_auto_run_picks_the_same_scheme() {
    let dir = tempfile::tempdir().unwrap();
    let (full, half) = (dir.path().join("full"), dir.path().join("half"));
    let base = [
        "domain.particles=[32,32]",
        "model.kbt=0.12",
        "output.every=4",
        "output.vtk_times=[]",
    ];
    let with_end = |t: &'static str| {
        let mut v = base.to_vec();
        v.push(t);
        v
    };
    ok(&run(&full, &with_end("time.t_end=24")), "full");
    ok(&run(&half, &with_end("time.t_end=12")), "half");
    let o = sphch()
        .args(["resume", "--t-end", "24"])
        .arg(&half)
        .output()
        .unwrap();
    let err = ok(&o, "resume");
    assert!(err.contains("picked \"convex_splitting\""), "{err}");
    let config = std::fs::read_to_string(half.join("config.toml")).unwrap();
    assert!(
        config.starts_with("# time.scheme = \"auto\" picked \"convex_splitting\""),
        "{config}"
    );
    assert_eq!(series(&full).text, series(&half).text);
}

/// Convex splitting at fixed Δt = 1, 10, 100, 1000, orders 1 and 2, to t = 3000 with
/// `output.every` = Δt (a row every step), 32 × 32 at the paper's kBT = 0.21: exit 0, bounded and
/// positive, mass to 1e-12, F non-increasing to 1e-12 relative from row to row; for Δt = 10 and
/// 100 the field separates (c_max > 0.9 by t = 3000). Δt = 1000 takes three steps and is still
/// homogeneous at t = 3000 (c in [0.3994, 0.4006]; the first step is a backward-Euler step of
/// 1000): only boundedness and energy are asked there.
///
/// Order 2 exception, measured: at Δt = 1 F rises by 8.8e-9 of itself on the third step (the
/// second BDF2 step, right after the backward-Euler start), then falls on every step. The proof
/// bounds the modified energy (F plus the H⁻¹ increment terms), not F, so the check from row to
/// row starts after the start-up (t ≥ 3 Δt) for order 2, and the first rows only have to stay
/// below F(0).
#[test]
fn convex_splitting_at_any_fixed_step_is_stable() {
    for order in [1, 2] {
        for dt in [1.0, 10.0, 100.0, 1000.0] {
            let dir = tempfile::tempdir().unwrap();
            let what = format!("order {order}, Δt = {dt}");
            let keys = [
                format!("time.order={order}"),
                format!("time.dt={dt:?}"),
                format!("output.every={dt:?}"),
            ];
            let mut sets = vec![
                "domain.particles=[32,32]",
                "time.scheme=convex_splitting",
                "time.adaptive=false",
                "time.t_end=3000",
                "output.vtk_times=[]",
            ];
            sets.extend(keys.iter().map(String::as_str));
            ok(&run(dir.path(), &sets), &what);
            let s = series(dir.path());
            assert_eq!(
                s.t.len(),
                (3000.0 / dt) as usize + 1,
                "{what}: a row a step"
            );
            s.assert_positive_and_conservative(&what);
            let from = if order == 1 { 0 } else { 3 };
            let (rise, at) = s.worst_rise(from);
            assert!(
                rise <= 1e-12,
                "{what}: F rose by {rise:e} (relative) at t = {at}"
            );
            assert!(
                s.energy.iter().all(|&f| f <= s.energy[0]),
                "{what}: F above F(0)"
            );
            if dt == 10.0 || dt == 100.0 {
                let hi = *s.c_max.last().unwrap();
                assert!(hi > 0.9, "{what}: not separated, c_max = {hi}");
            }
        }
    }
}
