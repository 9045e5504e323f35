//! Checkpoints, `sphch resume` and interruption, through the binary as a user meets them: a run
//! that is stopped (at its end, by a kill after a checkpoint, or by SIGTERM/SIGINT) and resumed
//! ends with the very field and time series of the run that was never stopped.

mod common;
use common::sphch;
use sphch::io::{read_snapshot, PvdCollection};
use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

/// The scene file of a resume test (`None`: the embedded validation scene) and its name.
#[derive(Clone, Copy)]
struct SceneFile<'a>(Option<&'a str>, &'a str);

const VALIDATION: SceneFile = SceneFile(None, "validation");

fn run_scene(file: SceneFile, out: &Path, sets: &[String]) -> Output {
    let mut cmd = sphch();
    cmd.arg("run");
    if let Some(f) = file.0 {
        cmd.arg(Path::new(env!("CARGO_MANIFEST_DIR")).join(f));
    }
    cmd.args(["--quiet", "--out"]).arg(out);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.output().unwrap()
}

fn run(out: &Path, sets: &[String]) -> Output {
    run_scene(VALIDATION, out, sets)
}

fn resume(dir: &Path, t_end: Option<f64>) -> Output {
    let mut cmd = sphch();
    cmd.args(["resume", "--quiet"]).arg(dir);
    if let Some(t) = t_end {
        cmd.args(["--t-end", &t.to_string()]);
    }
    cmd.output().unwrap()
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The scene's overrides for end time `t_end`.
fn scene(base: &[&str], t_end: f64) -> Vec<String> {
    let mut v: Vec<String> = base.iter().map(|s| s.to_string()).collect();
    v.push(format!("time.t_end={t_end:?}"));
    v
}

/// timeseries.csv as rows of fields, without the `wall_s` column (the one that may differ).
fn rows(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let wall = header.iter().position(|&h| h == "wall_s").unwrap();
    lines
        .map(|l| {
            let f: Vec<String> = l.split(',').map(str::to_string).collect();
            assert_eq!(f.len(), header.len(), "incomplete row `{l}`");
            f.into_iter()
                .enumerate()
                .filter(|(i, _)| *i != wall)
                .map(|(_, v)| v)
                .collect()
        })
        .collect()
}

fn pvd_times(dir: &Path, name: &str) -> Vec<f64> {
    PvdCollection::load(&dir.join(format!("{name}.pvd")))
        .unwrap()
        .entries()
        .iter()
        .map(|e| e.0)
        .collect()
}

/// The last snapshot's point data (c and mu, or the ternary fields).
fn final_fields(dir: &Path, name: &str) -> Vec<(String, Vec<f64>)> {
    let pvd = PvdCollection::load(&dir.join(format!("{name}.pvd"))).unwrap();
    let last = &pvd.entries().last().unwrap().1;
    read_snapshot(&dir.join(last)).unwrap().1
}

/// Same build, same thread count: the fields must agree bitwise (which implies the 1e-12 the
/// README promises across thread counts).
fn assert_same_final(a: &Path, b: &Path, name: &str, what: &str) {
    let (fa, fb) = (final_fields(a, name), final_fields(b, name));
    assert_eq!(fa.len(), fb.len());
    for ((na, va), (nb, vb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        let worst = va
            .iter()
            .zip(vb)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            va == vb,
            "{what}: final `{na}` differs, max |Δ| = {worst:e}"
        );
    }
}

fn assert_strictly_increasing(t: &[f64], what: &str) {
    assert!(
        t.windows(2).all(|w| w[0] < w[1]),
        "{what}: times not strictly increasing: {t:?}"
    );
}

/// Run to T; run to T/2 and `resume --t-end T`: the same final field and the same rows. Then
/// put the T/2 checkpoint back into the finished directory (as if the run had been killed right
/// after writing it) and add a torn row: `resume` drops what came after and re-reaches it.
fn resume_matches_uninterrupted(base: &[&str], t: f64, what: &str) {
    resume_matches_uninterrupted_in(VALIDATION, base, t, what)
}

fn resume_matches_uninterrupted_in(file: SceneFile, base: &[&str], t: f64, what: &str) {
    let name = file.1;
    let dir = tempfile::tempdir().unwrap();
    let (full, half) = (dir.path().join("full"), dir.path().join("half"));
    ok(&run_scene(file, &full, &scene(base, t)), what);
    ok(&run_scene(file, &half, &scene(base, t / 2.0)), what);
    let ck_half = std::fs::read(half.join("checkpoint.bin")).unwrap();
    let rows_half = rows(&half);
    ok(&resume(&half, Some(t)), what);
    assert!(std::fs::read_to_string(half.join("config.toml"))
        .unwrap()
        .contains(&format!("t_end = {t:?}")));
    assert_same_final(&full, &half, name, what);
    assert_eq!(rows(&full), rows(&half), "{what}: time series");
    let times = pvd_times(&half, name);
    assert_strictly_increasing(&times, what);
    assert_eq!(times.last(), Some(&t));
    // wall_s counts the whole run: it never goes back.
    let text = std::fs::read_to_string(half.join("timeseries.csv")).unwrap();
    let column = text
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|h| h == "wall_s");
    let wall: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(column.unwrap()).unwrap().parse().unwrap())
        .collect();
    assert!(wall.windows(2).all(|w| w[0] <= w[1]), "{what}: {wall:?}");

    // Killed after the T/2 checkpoint, with rows, snapshots and a torn row written after it.
    std::fs::write(half.join("checkpoint.bin"), &ck_half).unwrap();
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(half.join("timeseries.csv"))
        .unwrap();
    std::io::Write::write_all(&mut f, b"99999,1.5,0.25,3").unwrap();
    drop(f);
    ok(&resume(&half, None), what);
    assert_same_final(&full, &half, name, &format!("{what}, second resume"));
    assert_eq!(
        rows(&full),
        rows(&half),
        "{what}: time series, second resume"
    );
    assert_eq!(times, pvd_times(&half, name), "{what}: snapshots");
    assert!(rows_half.len() < rows(&half).len());
}

#[test]
fn resumed_adaptive_sbdf2_equals_the_uninterrupted_run_periodic_fft() {
    resume_matches_uninterrupted(
        &[
            "domain.particles=[32,32]",
            "output.every=16.0",
            "output.vtk_every=64.0",
            "output.vtk_times=[]",
        ],
        256.0,
        "periodic adaptive SBDF2",
    );
}

/// The ternary scene: two fields in the checkpoint, its own columns and snapshot arrays.
#[test]
fn resumed_ternary_run_equals_the_uninterrupted_run() {
    resume_matches_uninterrupted_in(
        SceneFile(Some("configs/ternary-periodic.toml"), "ternary-periodic"),
        &[
            "domain.particles=[24,24]",
            "output.every=4.0",
            "output.vtk_times=[8.0]",
            "output.checkpoint_every=8.0",
        ],
        24.0,
        "ternary",
    );
}

/// With thermal noise: each step's draw depends on the step number alone, so the resumed run
/// draws what the uninterrupted one drew. A dilute cap that binds at every particle (σ ≈ 0.02
/// against φ/100) must come back from the recorded config.
#[test]
fn resumed_noisy_ternary_run_equals_the_uninterrupted_run() {
    resume_matches_uninterrupted_in(
        SceneFile(Some("configs/ternary-periodic.toml"), "ternary-periodic"),
        &[
            "domain.particles=[24,24]",
            "model.noise=1e-4",
            "model.noise_cap=100.0",
            "time.adaptive=false",
            "time.order=1",
            "time.dt=0.5",
            "output.every=4.0",
            "output.vtk_times=[8.0]",
            "output.checkpoint_every=8.0",
        ],
        24.0,
        "ternary with thermal noise",
    );
}

#[test]
fn resumed_adaptive_convex_splitting_equals_the_uninterrupted_run() {
    resume_matches_uninterrupted(
        &[
            "time.scheme=convex_splitting",
            "domain.particles=[24,24]",
            "output.every=16.0",
            "output.vtk_every=64.0",
            "output.vtk_times=[]",
        ],
        128.0,
        "periodic adaptive convex splitting",
    );
}

#[test]
fn resumed_adaptive_sbdf2_equals_the_uninterrupted_run_free_surface_direct() {
    resume_matches_uninterrupted(
        &[
            "domain.particles=[32,32]",
            "domain.boundary=[\"periodic\",\"free_surface\"]",
            "solver.kind=direct",
            "output.every=16.0",
            "output.vtk_every=64.0",
            "output.vtk_times=[]",
        ],
        256.0,
        "free-surface adaptive SBDF2, direct solver",
    );
}

#[test]
fn resumed_explicit_run_equals_the_uninterrupted_run() {
    resume_matches_uninterrupted(
        &[
            "domain.particles=[32,32]",
            "time.scheme=explicit",
            "time.adaptive=false",
            "time.dt=0.015625",
            "output.every=0.25",
            "output.vtk_times=[0.5]",
        ],
        4.0,
        "explicit",
    );
}

/// Runs the 64 × 64 scene to t = 3000 (several seconds) and sends `signal` once stepping has
/// begun (two rows in the time series); returns the exit status and stderr.
fn interrupted_run(out: &Path, signal: &str) -> (Option<i32>, String) {
    let mut cmd = sphch();
    cmd.args(["run", "--out"]).arg(out);
    for s in [
        "domain.particles=[64,64]",
        "time.t_end=3000.0",
        "output.every=50.0",
        "output.vtk_times=[]",
    ] {
        cmd.args(["--set", s]);
    }
    let mut child = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let csv = out.join("timeseries.csv");
    while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the run did not start"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be interrupted"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let k = std::process::Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn sigterm_writes_a_checkpoint_and_resume_finishes_the_run_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut");
    let (code, err) = interrupted_run(&cut, "-TERM");
    assert_eq!(code, Some(143), "{err}");
    assert!(
        err.contains("interrupted by SIGTERM at t = ")
            && err.contains(&format!("resume with: sphch resume {}", cut.display())),
        "{err}"
    );
    assert!(cut.join("checkpoint.bin").exists());
    assert!(!cut.join("error.txt").exists());
    let before = rows(&cut); // asserts every row is complete
    assert!(before.len() >= 2 && before.len() < 61, "{}", before.len());
    assert_eq!(pvd_times(&cut, "validation"), vec![0.0]);

    let r = resume(&cut, None);
    ok(&r, "resume after SIGTERM");
    let full = dir.path().join("full");
    ok(
        &run(
            &full,
            &[
                "domain.particles=[64,64]".into(),
                "time.t_end=3000.0".into(),
                "output.every=50.0".into(),
                "output.vtk_times=[]".into(),
            ],
        ),
        "uninterrupted",
    );
    assert_eq!(rows(&full), rows(&cut), "time series");
    assert_eq!(pvd_times(&cut, "validation"), vec![0.0, 3000.0]);
    assert_same_final(
        &full,
        &cut,
        "validation",
        "interrupted by SIGTERM and resumed",
    );
}

#[test]
fn sigint_exits_130_with_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut");
    let (code, err) = interrupted_run(&cut, "-INT");
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("interrupted by SIGINT"), "{err}");
    let ck = sphch::checkpoint::read(&cut).unwrap();
    assert!(ck.t > 0.0 && ck.t < 3000.0 && ck.steps > 0);
    rows(&cut);
}

/// Refusals of `resume`: exit 2, a message saying why, nothing changed.
#[test]
fn resume_refuses_what_it_cannot_continue() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("r");
    let base = [
        "domain.particles=[24,24]",
        "output.every=1.0",
        "output.vtk_times=[]",
    ];
    ok(&run(&d, &scene(&base, 4.0)), "short run");
    let snapshot = |d: &Path| {
        [
            "timeseries.csv",
            "config.toml",
            "validation.pvd",
            "checkpoint.bin",
        ]
        .map(|f| std::fs::read(d.join(f)).unwrap())
    };
    let before = snapshot(&d);
    let refused = |o: Output, needle: &str| {
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(needle), "`{err}` should contain `{needle}`");
        assert_eq!(snapshot(&d), before, "{needle}: the directory changed");
    };
    refused(resume(&d, None), "already reached t_end = 4");
    refused(resume(&d, Some(2.0)), "--t-end 2");
    refused(resume(&d, Some(f64::NAN)), "--t-end NaN");
    let mut bad = before[3].clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 1;
    std::fs::write(d.join("checkpoint.bin"), &bad).unwrap();
    let o = resume(&d, Some(8.0));
    std::fs::write(d.join("checkpoint.bin"), &before[3]).unwrap();
    refused(o, "checksum");
    // A time series with fewer rows than the checkpoint wrote: not this run's directory.
    let text = String::from_utf8(before[0].clone()).unwrap();
    let short: String = text.lines().take(3).map(|l| format!("{l}\n")).collect();
    std::fs::write(d.join("timeseries.csv"), &short).unwrap();
    let o = resume(&d, Some(8.0));
    std::fs::write(d.join("timeseries.csv"), &before[0]).unwrap();
    refused(o, "does not match the checkpoint");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = resume(&empty, None);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("config.toml"));
    // And the extension works after all that.
    ok(&resume(&d, Some(8.0)), "extension");
    assert_eq!(pvd_times(&d, "validation"), vec![0.0, 4.0, 8.0]);
}
