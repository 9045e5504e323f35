//! The command line as a user meets it: run directories, snapshots that read back, refusals of
//! bad input with exit code 2 and nothing written.

mod common;
use common::sphch;
use sphch::io::{read_snapshot, PvdCollection};
use std::path::Path;

fn small_run(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut cmd = sphch();
    cmd.args(["run", "--quiet", "--out"]).arg(out);
    for a in [
        "domain.particles=[24,24]",
        "time.t_end=0.05",
        "output.every=0.01",
        "output.vtk_times=[0.02]",
    ] {
        cmd.args(["--set", a]);
    }
    for a in extra {
        cmd.args(["--set", a]);
    }
    cmd.output().unwrap()
}

#[test]
fn run_writes_config_timeseries_snapshots_and_pvd() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let r = small_run(&out, &[]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "step",
        "t",
        "dt",
        "energy",
        "mass",
        "interface",
        "c_min",
        "c_max",
        "wall_s",
    ] {
        assert!(
            header.split(',').any(|c| c == col),
            "column {col} in {header}"
        );
    }
    assert_eq!(csv.lines().count(), 1 + 6, "rows at t = 0, 0.01, ..., 0.05");
    let pvd = PvdCollection::load(&out.join("validation.pvd")).unwrap();
    let times: Vec<f64> = pvd.entries().iter().map(|e| e.0).collect();
    assert_eq!(times, vec![0.0, 0.02, 0.05]);
    let (points, data) = read_snapshot(&out.join(&pvd.entries()[2].1)).unwrap();
    assert_eq!(points.len(), 24 * 24);
    let names: Vec<&str> = data.iter().map(|d| d.0.as_str()).collect();
    assert_eq!(names, vec!["c", "mu"]);
    assert!(data[0].1.iter().all(|c| (c - 0.4).abs() < 1e-3));
    // The resolved config reproduces the run's scene.
    let resolved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        resolved.contains("particles = [24, 24]") && resolved.contains("interface_level"),
        "{resolved}"
    );
    // A second run into the same directory is refused and changes nothing.
    let before = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let again = small_run(&out, &[]);
    assert_eq!(again.status.code(), Some(2));
    assert_eq!(
        before,
        std::fs::read_to_string(out.join("timeseries.csv")).unwrap()
    );
}

#[test]
fn an_initial_file_reproduces_the_built_in_field_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    assert!(small_run(&a, &[]).status.success());
    // Write the t = 0 snapshot as x,y,c in reverse order.
    let (points, data) = read_snapshot(&a.join("validation_000000.vti")).unwrap();
    let mut text = String::from("x,y,c\n");
    for (p, c) in points.iter().zip(&data[0].1).rev() {
        text.push_str(&format!("{:?},{:?},{:?}\n", p[0], p[1], c));
    }
    let file = dir.path().join("init.csv");
    std::fs::write(&file, text).unwrap();
    let b = dir.path().join("b");
    let mut cmd = sphch();
    cmd.args(["run", "--quiet", "--out"]).arg(&b);
    let text = std::fs::read_to_string(a.join("config.toml")).unwrap();
    let cfg = text
        .replace(
            "kind = \"uniform_noise\"",
            &format!("kind = \"file\"\npath = {:?}", file.display().to_string()),
        )
        .lines()
        .filter(|l| {
            !l.starts_with("c0 =") && !l.starts_with("amplitude =") && !l.starts_with("seed =")
        })
        .collect::<Vec<_>>()
        .join("\n");
    let scene_file = dir.path().join("scene.toml");
    std::fs::write(&scene_file, cfg).unwrap();
    let r = cmd.arg(&scene_file).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in ["validation_000001.vti", "validation_000002.vti"] {
        assert_eq!(
            read_snapshot(&a.join(f)).unwrap().1,
            read_snapshot(&b.join(f)).unwrap().1,
            "{f}"
        );
    }
}

/// Run with overrides that must be refused: exit 2, the message names `needle`, nothing created.
fn refused(extra: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let r = small_run(&out, extra);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{extra:?}: {err}");
    assert!(
        err.contains(needle),
        "{extra:?}: message `{err}` should name `{needle}`"
    );
    assert!(!out.exists(), "{extra:?}: the output directory was created");
}

#[test]
fn bad_input_is_refused_before_anything_is_written() {
    refused(&["model.omgea=1"], "omgea");
    refused(&["model.kbt=0"], "model.kbt");
    refused(&["model.kbt=-0.2"], "> 0");
    refused(&["initial.c0=1.5"], "initial.c0");
    refused(&["domain.particles=[0,24]"], "domain.particles");
    refused(&["time.dt=0"], "time.dt");
    refused(&["time.dt=-1"], "time.dt");
    refused(
        &[
            "time.scheme=explicit",
            "time.dt=0.05",
            "time.adaptive=false",
            "output.every=0.05",
            "output.vtk_times=[]",
        ],
        "stability limit",
    );
    refused(&["domain.boundary=[\"periodic\",\"wall\"]"], "free_surface");
    refused(&["domain.particles=[100000,100000]"], "GB");
    // c0 ± amplitude must stay inside (0, 1) under the logarithmic free energy.
    refused(&["initial.amplitude=0.45"], "initial.amplitude");
    refused(&["initial.c0=0.02", "initial.amplitude=0.03"], "(0, 1)");
    // Schedules that would not fit: refused before the schedule is built.
    refused(&["output.every=1e-300"], "output.every");
    refused(&["output.vtk_every=1e-9"], "output.vtk_every");
    refused(&["output.checkpoint_every=0"], "output.checkpoint_every");
}

/// TOML allows nan and inf; no key takes them (bar `time.dt_max = inf`, no limit). Every numeric
/// key, also those the scheme ignores and array entries, is refused naming the key.
#[test]
fn nan_and_inf_are_refused_in_every_numeric_key() {
    let keys = [
        "domain.spacing",
        "kernel.support_radius",
        "model.omega",
        "model.kbt",
        "model.kappa",
        "model.mobility",
        "initial.c0",
        "initial.amplitude",
        "time.dt",
        "time.t_end",
        "time.tol",
        "time.dt_min",
        "time.dt_initial",
        "time.stabilization",
        "solver.tol",
        "output.every",
        "output.vtk_every",
        "output.interface_level",
        "output.checkpoint_every",
    ];
    for key in keys {
        for v in ["nan", "inf", "-inf"] {
            refused(&[&format!("{key}={v}")], &format!("key `{key}`"));
        }
    }
    refused(&["kernel.smoothing_length=nan"], "kernel.smoothing_length");
    refused(&["output.vtk_times=[0.01, nan]"], "output.vtk_times[1]");
    refused(&["time.dt_max=nan"], "time.dt_max");
    refused(&["time.dt_max=-inf"], "time.dt_max");
    // Explicit scheme: the adaptive keys are unused, and still refused when not finite.
    refused(
        &[
            "time.scheme=explicit",
            "time.adaptive=false",
            "time.dt=0.001",
            "time.tol=nan",
        ],
        "key `time.tol`",
    );
    // In a scene file the same holds.
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(
        &scene,
        sphch::config::VALIDATION_SCENE.replace("mobility = 1.0", "mobility = nan"),
    )
    .unwrap();
    let out = dir.path().join("never");
    let r = sphch()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .arg(&scene)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("model.mobility") && err.contains("s.toml"),
        "{err}"
    );
    assert!(!out.exists());
}

/// An explicit step far above the stability limit (forced; 0.25 is above even the biharmonic
/// limit 0.077, so the noise grows fourfold per step) blows up: exit 3, error.txt says
/// where, why and what to try, and everything written before is good (no NaN anywhere).
#[test]
fn a_numerical_failure_leaves_a_coherent_directory() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("blowup");
    let r = sphch()
        .args(["run", "--quiet", "--force", "--out"])
        .arg(&out)
        .args([
            "--set",
            "domain.particles=[24,24]",
            "--set",
            "time.scheme=explicit",
            "--set",
            "time.adaptive=false",
            "--set",
            "time.dt=0.25",
            "--set",
            "time.t_end=20.0",
            "--set",
            "output.every=0.25",
            "--set",
            "output.vtk_times=[0.25, 0.5, 10.0]",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(3), "{err}");
    let report = std::fs::read_to_string(out.join("error.txt")).unwrap();
    for needle in [
        "numerical failure at step ",
        ", t = ",
        "Suggestion:",
        "time.dt",
    ] {
        assert!(
            report.contains(needle),
            "error.txt lacks `{needle}`: {report}"
        );
    }
    assert!(
        report.contains("NaN") || report.contains("left (0, 1)"),
        "cause: {report}"
    );
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(!rows.is_empty() && rows.len() < 200, "{} rows", rows.len());
    for row in &rows {
        let fields: Vec<f64> = row.split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(fields.len(), sphch::run::COLUMNS.len(), "{row}");
        assert!(fields.iter().all(|v| v.is_finite()), "{row}");
        assert!(fields[6] > 0.0 && fields[7] < 1.0, "c inside (0, 1): {row}");
    }
    let pvd = PvdCollection::load(&out.join("validation.pvd")).unwrap();
    assert!(!pvd.entries().is_empty());
    for (_, file) in pvd.entries() {
        let (_, data) = read_snapshot(&out.join(file)).unwrap();
        assert!(
            data.iter().all(|(_, v)| v.iter().all(|x| x.is_finite())),
            "{file} holds a non-finite value"
        );
    }
    // The last checkpoint is good too: resuming fails the same way, at the same step.
    let again = sphch()
        .args(["resume", "--quiet"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(3));
    let report2 = std::fs::read_to_string(out.join("error.txt")).unwrap();
    assert_eq!(report.lines().next(), report2.lines().next());
}

#[test]
fn malformed_initial_files_name_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str); 12] = [
        ("MISSING", "cannot read"),
        ("", "empty file"),
        // A file cut off in the middle of a row.
        ("x,y,c\n0.5,0.5,0.4\n1.5,0.5", "line 3: 2 columns"),
        ("x,y,c\n0.5,0.5,nan\n", "not a finite number"),
        ("x,y,c\n0.5,inf,0.4\n", "not a finite number"),
        ("x,y,c\n0.5,0.5,0.0\n", "outside (0, 1)"),
        ("x,y,c\n0.5,0.5,0.4\n0.5,0.5,0.4\n", "line 3"),
        ("x,y,c\n0.5,0.5,abc\n", "line 2"),
        ("x,y,c\n0.5,0.5,1.4\n", "outside (0, 1)"),
        ("x,y,c\n0.7,0.5,0.4\n", "matches no particle"),
        ("x,y,c\n0.5,0.5,0.4\n", "missing"),
        ("a,b\n", "header"),
    ];
    for (i, (content, needle)) in cases.iter().enumerate() {
        let file = dir.path().join(format!("bad{i}.csv"));
        if *content != "MISSING" {
            std::fs::write(&file, content).unwrap();
        }
        let p = format!("initial.path={:?}", file.display().to_string());
        let scene = dir.path().join(format!("s{i}.toml"));
        let text = sphch::config::VALIDATION_SCENE.replace(
            "kind = \"uniform_noise\"\nc0 = 0.4\namplitude = 5e-4\nseed = 1",
            "kind = \"file\"",
        );
        std::fs::write(&scene, text).unwrap();
        let out = dir.path().join(format!("out{i}"));
        let r = sphch()
            .args(["run", "--quiet", "--out"])
            .arg(&out)
            .arg(&scene)
            .args(["--set", "domain.particles=[24,24]", "--set", &p])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{content}: {err}");
        assert!(err.contains(needle), "`{err}` should contain `{needle}`");
        assert!(!out.exists());
    }
}

#[test]
fn check_warns_for_the_wide_kernel_only() {
    let run = |extra: &[&str]| {
        let mut c = sphch();
        c.arg("check");
        for e in extra {
            c.args(["--set", e]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success());
        String::from_utf8(o.stdout).unwrap()
    };
    let default = run(&[]);
    assert!(
        default.contains("neighbours per particle 28..28"),
        "{default}"
    );
    assert!(default.contains("fastest wavelength 11.6"), "{default}");
    assert!(!default.contains("warning:"));
    let wide = run(&["kernel.smoothing_length=3.1"]);
    assert!(wide.contains("neighbours per particle 276..276"), "{wide}");
    assert!(wide.lines().any(|l| l.starts_with("warning:")), "{wide}");
}

/// Every column of a time series but `wall_s`.
fn without_wall(csv: &str) -> Vec<String> {
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let wall = header.iter().position(|c| *c == "wall_s").unwrap();
    csv.lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(wall);
            cells.join(",")
        })
        .collect()
}

/// The overrides a user types first (issue: "One shape for every variant"): each runs with a note
/// naming what was ignored, and the recorded config.toml runs again without notes, bitwise.
#[test]
fn overrides_across_variants_run_with_notes_and_their_record_reruns_bitwise() {
    let dir = tempfile::tempdir().unwrap();
    let ic = dir.path().join("ic.csv");
    let mut text = String::from("x,y,c\n");
    for iy in 0..40 {
        for ix in 0..32 {
            let c = if iy < 20 {
                0.4 + 1e-3 * ((ix * 7 + iy * 3) % 5) as f64
            } else {
                0.01
            };
            text.push_str(&format!("{},{},{c}\n", ix as f64 + 0.5, iy as f64 + 0.5));
        }
    }
    std::fs::write(&ic, text).unwrap();
    let membrane = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/membrane.toml");
    let cases: Vec<(Option<&Path>, Vec<String>, Vec<&str>)> = vec![
        (
            None,
            vec!["time.t_end=100".into()],
            vec!["`output.vtk_times`", "500"],
        ),
        (
            None,
            // The default scene leaves the implicit schemes' keys at their defaults; those
            // given here belong to them, not to the explicit scheme.
            vec![
                "time.scheme=explicit".into(),
                "time.dt=0.001".into(),
                "time.t_end=0.1".into(),
                "time.tol=1e-5".into(),
                "time.dt_initial=0.1".into(),
            ],
            vec!["`time.tol`", "`time.dt_initial`"],
        ),
        (
            Some(&membrane),
            vec![
                "initial.kind=file".into(),
                format!("initial.path={}", ic.display()),
                "time.t_end=2".into(),
            ],
            vec!["`initial.layers`", "`initial.amplitude`", "`initial.seed`"],
        ),
    ];
    for (k, (scene, sets, noted)) in cases.into_iter().enumerate() {
        let out = dir.path().join(format!("case{k}"));
        let mut cmd = sphch();
        cmd.arg("run");
        if let Some(s) = scene {
            cmd.arg(s);
        }
        cmd.args(["--quiet", "--out"]).arg(&out);
        // Small boxes keep the test short; the membrane case matches the initial file's lattice.
        let size = if scene.is_some() {
            "[32,40]"
        } else {
            "[32,32]"
        };
        cmd.args(["--set", &format!("domain.particles={size}")]);
        for s in &sets {
            cmd.args(["--set", s]);
        }
        let r = cmd.output().unwrap();
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert!(r.status.success(), "case {k}: {stderr}");
        for key in noted {
            assert!(
                stderr
                    .lines()
                    .any(|l| l.starts_with("sphch: note:") && l.contains(key)),
                "case {k}: no note on {key}: {stderr}"
            );
        }
        let again = dir.path().join(format!("case{k}-again"));
        let r2 = sphch()
            .arg("run")
            .arg(out.join("config.toml"))
            .args(["--quiet", "--out"])
            .arg(&again)
            .output()
            .unwrap();
        let stderr2 = String::from_utf8_lossy(&r2.stderr);
        assert!(r2.status.success(), "case {k} rerun: {stderr2}");
        // The record reads without notes on keys; what auto picks is said on every run.
        assert!(
            stderr2
                .lines()
                .all(|l| !l.contains("note:") || l.contains("time.scheme = \"auto\" picked")),
            "case {k} rerun: {stderr2}"
        );
        let a = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
        let b = std::fs::read_to_string(again.join("timeseries.csv")).unwrap();
        assert_eq!(without_wall(&a), without_wall(&b), "case {k}");
    }
}

/// Newton solves that stop at round-off stagnation rather than at `solver.newton_tol` are
/// counted and named at the end of the run: a deep quench (kBT = 0.05, c within 1e-9 of 1)
/// has some, a moderate one (kBT = 0.1) none.
#[test]
fn stagnated_newton_solves_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let stderr_of = |kbt: &str| {
        let out = dir.path().join(format!("kbt-{kbt}"));
        let o = sphch()
            .args(["run", "--out"])
            .arg(&out)
            .args(["--set", "domain.particles=[32,32]"])
            .args(["--set", &format!("model.kbt={kbt}")])
            .args(["--set", "time.scheme=convex_splitting"])
            .args(["--set", "time.t_end=200"])
            .args(["--set", "output.vtk_times=[]"])
            .output()
            .unwrap();
        assert!(o.status.success(), "kbt {kbt}: {o:?}");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let deep = stderr_of("0.05");
    let line = deep
        .lines()
        .find(|l| l.contains("round-off stagnation"))
        .unwrap_or_else(|| panic!("no stagnation note in {deep}"));
    let count: u64 = line
        .split_whitespace()
        .find_map(|w| w.parse().ok())
        .expect("a count");
    assert!(count > 0, "{line}");
    let moderate = stderr_of("0.1");
    assert!(!moderate.contains("stagnation"), "{moderate}");
}

/// `sphch check` with `--set`s, its exit status and its output.
fn check(extra: &[&str]) -> (Option<i32>, String, String) {
    let mut c = sphch();
    c.arg("check");
    for e in extra {
        c.args(["--set", e]);
    }
    let o = c.output().unwrap();
    (
        o.status.code(),
        String::from_utf8(o.stdout).unwrap(),
        String::from_utf8(o.stderr).unwrap(),
    )
}

/// The numbers of a report line after `label`, as printed.
fn numbers_after<'a>(out: &'a str, label: &str) -> Vec<&'a str> {
    let line = out
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no `{label}` line in {out}"));
    line[label.len()..]
        .split([' ', '/', ',', ':', '(', ')', '[', ']'])
        .filter(|w| w.parse::<f64>().is_ok())
        .collect()
}

/// Issue 29: a Flory–Huggins binodal of 2e-10 prints in exponent form, not as `0.0000000`.
/// Chains of 300 against 1 at χ = 0.75: phases 2.097e-10 and 0.4657 (common tangent solved
/// by hand, in Python, to 1e-12).
#[test]
fn check_prints_small_quantities_so_that_they_show() {
    let (code, out, err) = check(&[
        "domain.particles=[24,24]",
        "model.free_energy=flory_huggins",
        "model.kbt=1.0",
        "model.n1=300",
        "model.n2=1",
        "model.chi=0.75",
        "initial.c0=0.2",
    ]);
    assert_eq!(code, Some(0), "{err}");
    let b = numbers_after(&out, "phase diagram: binodal");
    assert!(b[0].contains("e-10"), "{b:?}: {out}");
    let lean: f64 = b[0].parse().unwrap();
    assert!((lean / 2.0972717e-10 - 1.0).abs() < 1e-3, "{lean}");
    assert_eq!(b[1], "0.4657", "{out}");
    // No quantity of the report prints as zeros: a zero is `0`.
    for l in out.lines() {
        assert!(!l.contains("0.0000"), "{l}");
    }
    // A tiny explicit limit shows too: κ = 1e4 makes dt < ~1e-5.
    let (code, out, err) = check(&["domain.particles=[24,24]", "model.kappa=1e4"]);
    assert_eq!(code, Some(0), "{err}");
    let limit = numbers_after(&out, "explicit stability:")[2];
    assert!(limit.contains('e'), "{limit}: {out}");
}

/// The `interface` column follows the free energy: with Flory–Huggins (phases 7.2e-5 and
/// 0.473) the default level is their midpoint, 0.2365, not the regular solution's 0.5, which no
/// interface would pass; a level outside the phases is warned about by `check` and `run`.
#[test]
fn the_interface_level_follows_the_free_energy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fh");
    let r = sphch()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .args([
            "--set",
            "domain.particles=[32,32]",
            "--set",
            "model.free_energy=flory_huggins",
            "--set",
            "model.kbt=1.0",
            "--set",
            "model.n1=100",
            "--set",
            "model.n2=1",
            "--set",
            "model.chi=0.77",
            "--set",
            "model.kappa=0.5",
            "--set",
            "initial.c0=0.2",
            "--set",
            "initial.amplitude=0.02",
            "--set",
            "time.t_end=300",
            "--set",
            "output.every=10",
            "--set",
            "output.vtk_times=[]",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(!err.contains("warning:"), "{err}");
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("interface_level = 0.236"), "{config}");
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|c| *c == "interface").unwrap();
    let (cmax, interface): (Vec<f64>, Vec<f64>) = csv
        .lines()
        .skip(1)
        .map(|l| {
            let cells: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            let c_max = header.iter().position(|c| *c == "c_max").unwrap();
            (cells[c_max], cells[col])
        })
        .unzip();
    // Separated: the rich phase near 0.47, and an interface of many spacings around it.
    let last = interface.len() - 1;
    assert!(cmax[last] > 0.4 && cmax[last] < 0.5, "{cmax:?}");
    assert!(interface[last] > 20.0, "{interface:?}");
    // A level above the rich phase: warned about, naming the key, the value and the range.
    let (code, out, err) = check(&["output.interface_level=0.999"]);
    assert_eq!(code, Some(0), "{err}");
    let warning = out
        .lines()
        .find(|l| l.starts_with("warning:") && l.contains("output.interface_level"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        warning.contains("= 0.999") && warning.contains("(0.0"),
        "{warning}"
    );
    let r = small_run(
        &dir.path().join("warned"),
        &["output.interface_level=0.999"],
    );
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(
        err.lines()
            .any(|l| l.starts_with("sphch: warning:")
                && l.contains("`output.interface_level` = 0.999")),
        "{err}"
    );
    let (_, out, _) = check(&[]);
    assert!(!out.contains("warning:"), "{out}");
}

/// A scene written by hand with only `t_end` in `[time]` gets the shipped scenes' scheme:
/// auto with adaptive steps (order 2, tol 5e-6, first step 0.01). The explicit scheme still
/// needs its step.
#[test]
fn a_time_table_with_only_t_end_runs_with_the_shipped_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("hand.toml");
    std::fs::write(
        &scene,
        "name = \"hand\"\n\
         [domain]\nparticles = [24, 24]\nboundary = [\"periodic\", \"periodic\"]\n\
         [kernel]\nkind = \"quintic\"\nsupport_radius = 3.1\n\
         [model]\nfree_energy = \"regular_solution\"\nomega = 1.0\nkbt = 0.21\nkappa = 2.0\nmobility = 1.0\n\
         [initial]\nkind = \"uniform_noise\"\nc0 = 0.4\namplitude = 5e-4\n\
         [time]\nt_end = 0.5\n",
    )
    .unwrap();
    let o = sphch().arg("check").arg(&scene).output().unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("scheme: auto; time.scheme = \"auto\" picks"),
        "{out}"
    );
    let run = dir.path().join("run");
    let o = sphch()
        .arg("run")
        .arg(&scene)
        .args(["--quiet", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let time = &config[config.find("[time]").unwrap()..];
    let time = &time[..time.find("\n\n").unwrap_or(time.len())];
    for key in [
        "scheme = \"auto\"",
        "order = 2",
        "adaptive = true",
        "tol = 0.000005",
        "dt_initial = 0.01",
    ] {
        assert!(time.lines().any(|l| l == key), "{key} in {time}");
    }
    let o = sphch()
        .arg("check")
        .arg(&scene)
        .args(["--set", "time.scheme=explicit"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("`time.dt` is required") && err.contains("explicit"),
        "{err}"
    );
}
