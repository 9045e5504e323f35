//! Property tests: whatever text a user feeds in — a mangled scene file, a wild `--set`, a broken
//! initial CSV — the parsers answer with a value or an error, never a panic. The scene side stops
//! before `Scene::build` (which allocates by the scene's size) but includes the output schedule.
//! A run directory's files (the `.pvd`, a `.vti`, `timeseries.csv`) mutated, truncated, replaced by
//! garbage or by another file: `analyze`, `figures`, `compare` and `resume` exit 0 or 2, and a
//! refusal names the file (and the line for a text file).

use proptest::prelude::*;
use sphch::config::{self, VALIDATION_SCENE};
use sphch::geometry::{Boundary, Lattice};
use sphch::run::output_schedule;
use sphch::scene::{read_field_csv, Sites};

/// Values a mutation may put in place of another: edge cases of every TOML type.
const VALUES: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "0",
    "-0.0",
    "-1",
    "1e308",
    "1e-320",
    "18446744073709551615",
    "-9223372036854775808",
    "\"\"",
    "\"explicit\"",
    "\"free_surface\"",
    "true",
    "[]",
    "[1]",
    "[2, 2]",
    "[0, 5]",
    "[1e9, 1e9]",
    "[\"periodic\"]",
    "{ a = 1 }",
    "0.5",
    "3.1",
    "1e-3",
    "2",
    "1979-05-27",
];

#[derive(Clone, Debug)]
enum Mutation {
    Delete(usize),
    /// Swap the values of two `key = value` lines.
    Swap(usize, usize),
    /// Replace a line's value by one of `VALUES`.
    Value(usize, usize),
    /// Insert text before a line.
    Insert(usize, String),
    /// Overwrite bytes at a position (taken modulo the length).
    Bytes(usize, Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Delete),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
        (any::<usize>(), 0..VALUES.len()).prop_map(|(a, v)| Mutation::Value(a, v)),
        (
            any::<usize>(),
            prop_oneof![
                "[a-z_.]{1,12} = [-+0-9.e]{1,8}",
                "\\[[a-z]{1,8}\\]",
                "[ -~]{0,30}",
                Just("[time]\nt_end = 1.0".to_string()),
                Just("[output]\ncheckpoint_every = nan".to_string()),
            ]
        )
            .prop_map(|(a, s)| Mutation::Insert(a, s)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(a, b)| Mutation::Bytes(a, b)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let n = lines.len().max(1);
    match m {
        Mutation::Delete(i) => {
            if !lines.is_empty() {
                lines.remove(i % n);
            }
        }
        Mutation::Swap(a, b) => {
            let (a, b) = (a % n, b % n);
            let split = |l: &str| {
                l.split_once('=')
                    .map(|(k, v)| (k.to_string(), v.to_string()))
            };
            if let (Some((ka, va)), Some((kb, vb))) = (
                lines.get(a).and_then(|l| split(l)),
                lines.get(b).and_then(|l| split(l)),
            ) {
                lines[a] = format!("{ka}={vb}");
                lines[b] = format!("{kb}={va}");
            }
        }
        Mutation::Value(a, v) => {
            let a = a % n;
            if let Some((k, _)) = lines.get(a).and_then(|l| l.split_once('=')) {
                lines[a] = format!("{k}= {}", VALUES[*v]);
            }
        }
        Mutation::Insert(a, s) => lines.insert(a % (lines.len() + 1), s.clone()),
        Mutation::Bytes(a, b) => {
            let mut bytes = lines.join("\n").into_bytes();
            if !bytes.is_empty() {
                let at = a % bytes.len();
                for (k, &x) in b.iter().enumerate() {
                    if at + k < bytes.len() {
                        bytes[at + k] = x;
                    }
                }
            }
            return String::from_utf8_lossy(&bytes).into_owned();
        }
    }
    lines.join("\n")
}

/// What an accepted scene must satisfy: its schedule is sorted and ends at t_end, and its
/// resolved form parses back, without notes, to the same scene.
fn check_accepted(cfg: &config::SceneConfig) {
    let t_end = cfg.time.t_end;
    assert!(t_end.is_finite() && t_end > 0.0);
    if t_end / cfg.output.every < 1e5 {
        let s = output_schedule(cfg);
        assert!(s.windows(2).all(|w| w[0].0 < w[1].0));
        assert_eq!(s.last().map(|e| e.0), Some(t_end));
    }
    let recorded = cfg.to_toml().expect("an accepted scene serialises");
    let again = config::parse_in(&recorded, "resolved", None, &[]).expect("resolved scene parses");
    assert!(again.notes.is_empty(), "{:?}", again.notes);
    assert_eq!(&again.scene, cfg);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn mutated_scene_files_never_panic(ms in prop::collection::vec(mutation(), 1..5)) {
        let mut text = VALIDATION_SCENE.to_string();
        for m in &ms {
            text = apply(&text, m);
        }
        if let Ok(cfg) = config::parse(&text, "fuzz", &[]) {
            check_accepted(&cfg);
        }
    }

    #[test]
    fn arbitrary_overrides_never_panic(
        key in prop_oneof![
            "[a-z_]{1,10}(\\.[a-z_]{1,12}){0,3}",
            prop::sample::select(vec![
                "time.t_end", "time.dt", "output.every", "output.vtk_times", "domain.particles",
                "domain.boundary", "kernel.support_radius", "kernel.smoothing_length",
                "initial.amplitude", "model", "time", "name", "output.checkpoint_every",
            ]).prop_map(str::to_string),
            "[ -~]{0,12}",
        ],
        value in prop_oneof![
            prop::sample::select(VALUES.to_vec()).prop_map(str::to_string),
            "[ -~]{0,16}",
        ],
    ) {
        if let Ok(cfg) = config::parse(VALIDATION_SCENE, "fuzz", &[format!("{key}={value}")]) {
            check_accepted(&cfg);
        }
    }

    #[test]
    fn arbitrary_initial_files_never_panic(
        rows in prop::collection::vec(
            prop_oneof![
                // Mostly plausible rows on a 4 × 4 lattice, with broken ones mixed in.
                (0..5u8, 0..5u8, prop::sample::select(vec!["0.4", "0.5", "1", "0", "nan", "-inf", "1e-300", "x", ""]))
                    .prop_map(|(i, j, c)| format!("{}.5,{}.5,{c}", i, j)),
                "[-0-9.,e ]{0,20}",
                "[ -~]{0,20}",
            ],
            0..24,
        ),
        header in prop::sample::select(vec!["x,y,c", "x, y, c", "x,y", "c,x,y", ""]),
        raw in prop::collection::vec(any::<u8>(), 0..64),
        log in any::<bool>(),
    ) {
        let lattice = Lattice::new(vec![4, 4], 1.0, vec![Boundary::Periodic, Boundary::FreeSurface]);
        let dir = tempfile::tempdir().unwrap();
        let text = format!("{header}\n{}", rows.join("\n"));
        for (name, bytes) in [("a.csv", text.into_bytes()), ("b.csv", raw)] {
            let path = dir.path().join(name);
            std::fs::write(&path, &bytes).unwrap();
            if let Ok(field) = read_field_csv(&path, &Sites::Lattice(&lattice), log) {
                prop_assert_eq!(field.len(), 16);
                prop_assert!(field.iter().all(|c| c.is_finite()));
                if log {
                    prop_assert!(field.iter().all(|&c| c > 0.0 && c < 1.0));
                }
            }
        }
    }

    /// A complete, valid file in any row order is accepted with exactly its values.
    #[test]
    fn a_complete_initial_file_reads_back_exactly(
        values in prop::collection::vec(0.001f64..0.999, 16),
        order in Just((0..16usize).collect::<Vec<_>>()).prop_shuffle(),
    ) {
        let lattice = Lattice::new(vec![4, 4], 1.0, vec![Boundary::Periodic, Boundary::Periodic]);
        let mut text = String::from("x,y,c\n");
        for &k in &order {
            text.push_str(&format!("{}.5,{}.5,{:?}\n", k % 4, k / 4, values[k]));
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.csv");
        std::fs::write(&path, text).unwrap();
        prop_assert_eq!(read_field_csv(&path, &Sites::Lattice(&lattice), true).unwrap(), values);
    }
}

// ---------------------------------------------------------------------------
// Run directories: whatever happened to a run's files, the commands that read them (`analyze`,
// `figures`, `compare`, `resume`) exit 0 or 2 — never panic — and a refusal names the file.
// ---------------------------------------------------------------------------

mod common;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A small finished run (8 × 8 to t = 2, snapshots at 0, 1, 2), written once per test process.
fn fixture() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("properties-rundir");
        let _ = std::fs::remove_dir_all(&dir);
        let o = common::sphch()
            .args(["run", "--quiet", "--force", "--out"])
            .arg(&dir)
            .args([
                "--set",
                "domain.particles=[8,8]",
                "--set",
                "time.t_end=2",
                "--set",
                "output.every=0.5",
                "--set",
                "output.vtk_times=[1.0]",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        dir
    })
}

/// A fresh copy of the fixture in `into/name`.
fn copy_run(into: &Path, name: &str) -> PathBuf {
    let to = into.join(name);
    std::fs::create_dir_all(&to).unwrap();
    for e in std::fs::read_dir(fixture()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to
}

const RUN_FILES: &[&str] = &["validation.pvd", "validation_000001.vti", "timeseries.csv"];

#[derive(Clone, Copy, Debug)]
enum Reader {
    Analyze,
    Figures,
    /// `compare RUN REFERENCE` with the damaged run first, or second.
    Compare(bool),
    Resume,
}

/// Run `reader` on the damaged directory `dir` (with an intact `reference` for compare).
fn read_with(reader: Reader, dir: &Path, reference: &Path) -> std::process::Output {
    let mut cmd = common::sphch();
    match reader {
        Reader::Analyze => cmd.arg("analyze").arg(dir),
        Reader::Figures => cmd.arg("figures").arg(dir),
        Reader::Compare(first) => {
            let (a, b) = if first {
                (dir, reference)
            } else {
                (reference, dir)
            };
            cmd.arg("compare").arg(a).arg(b)
        }
        Reader::Resume => cmd.args(["resume", "--quiet", "--t-end", "2.5"]).arg(dir),
    };
    cmd.output().unwrap()
}

fn reader() -> impl Strategy<Value = Reader> {
    prop_oneof![
        Just(Reader::Analyze),
        Just(Reader::Figures),
        any::<bool>().prop_map(Reader::Compare),
        Just(Reader::Resume),
    ]
}

/// Whether `reader` reads `file` at all (resume keeps the snapshots unread; analyze needs no
/// time series).
fn reads(reader: Reader, file: &str) -> bool {
    match reader {
        Reader::Resume => !file.ends_with(".vti"),
        Reader::Analyze => file != "timeseries.csv",
        _ => true,
    }
}

fn check_no_panic(o: &std::process::Output) -> Result<String, TestCaseError> {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    prop_assert!(!err.contains("panicked"), "panic: {}", err);
    prop_assert!(
        matches!(o.status.code(), Some(0) | Some(2)),
        "exit {:?}: {}",
        o.status.code(),
        err
    );
    Ok(err)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Line and byte mutations of one file: the reader accepts the result or refuses it with exit
    /// 2 and a message that names a file of the run (the damaged one, or one it points to).
    #[test]
    fn mutated_run_files_never_panic(
        file in prop::sample::select(RUN_FILES.to_vec()),
        ms in prop::collection::vec(mutation(), 1..4),
        reader in reader(),
    ) {
        let tmp = tempfile::tempdir().unwrap();
        let dir = copy_run(tmp.path(), "run");
        let reference = copy_run(tmp.path(), "reference");
        let path = dir.join(file);
        let mut text = std::fs::read_to_string(&path).unwrap();
        for m in &ms {
            text = apply(&text, m);
        }
        std::fs::write(&path, &text).unwrap();
        let o = read_with(reader, &dir, &reference);
        let err = check_no_panic(&o)?;
        if o.status.code() == Some(2) {
            prop_assert!(
                err.contains(file) || err.contains(".vti") || err.contains(".pvd")
                    || err.contains(&*dir.to_string_lossy()),
                "{:?} on {}: {}", reader, file, err
            );
        }
    }

    /// Garbage, a truncated file, or another file's contents in place of one the reader needs:
    /// always exit 2, the message names the file, and the line for the text files (.pvd, .csv).
    #[test]
    fn garbage_truncated_and_foreign_run_files_are_refused(
        file in prop::sample::select(RUN_FILES.to_vec()),
        damage in prop_oneof![
            prop::collection::vec(any::<u8>(), 1..200).prop_map(Damage::Garbage),
            (0.0..1.0f64).prop_map(Damage::Truncate),
            prop::sample::select(vec!["config.toml", "validation.pvd", "timeseries.csv", "validation_000000.vti"])
                .prop_map(Damage::Foreign),
        ],
        reader in reader(),
    ) {
        prop_assume!(reads(reader, file));
        if let Damage::Foreign(other) = damage {
            prop_assume!(other != file && !(other.ends_with(".vti") && file.ends_with(".vti")));
        }
        let tmp = tempfile::tempdir().unwrap();
        let dir = copy_run(tmp.path(), "run");
        let reference = copy_run(tmp.path(), "reference");
        let path = dir.join(file);
        let bytes = std::fs::read(&path).unwrap();
        let damaged = match &damage {
            Damage::Garbage(g) => g.clone(),
            Damage::Truncate(at) => {
                // Cut before the root element closes (.pvd, .vti), or within a line (.csv), so
                // that what remains is not a shorter valid file.
                let end = if file.ends_with(".csv") {
                    bytes.len() - 1
                } else {
                    bytes.iter().rposition(|&b| b == b'<').unwrap()
                };
                let mut cut = ((at * end as f64) as usize).min(end - 1);
                if file.ends_with(".csv") {
                    while cut > 0 && bytes[cut - 1] == b'\n' {
                        cut -= 1;
                    }
                }
                bytes[..cut].to_vec()
            }
            Damage::Foreign(other) => std::fs::read(dir.join(other)).unwrap(),
        };
        std::fs::write(&path, &damaged).unwrap();
        let o = read_with(reader, &dir, &reference);
        let err = check_no_panic(&o)?;
        prop_assert_eq!(o.status.code(), Some(2), "{:?} on damaged {}: accepted", reader, file);
        prop_assert!(err.contains(file), "{:?} on {}: {}", reader, file, err);
        if !file.ends_with(".vti") {
            prop_assert!(err.contains(", line "), "{:?} on {}: no line in {}", reader, file, err);
        }
    }
}

#[derive(Clone, Debug)]
enum Damage {
    Garbage(Vec<u8>),
    /// Keep this fraction of the file.
    Truncate(f64),
    /// The contents of another file of the run.
    Foreign(&'static str),
}

/// A well-formed collection that lists no snapshot is refused by every reader that needs one.
#[test]
fn an_empty_collection_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = copy_run(tmp.path(), "run");
    let reference = copy_run(tmp.path(), "reference");
    let path = dir.join("validation.pvd");
    let text = std::fs::read_to_string(&path).unwrap();
    let kept: String = text
        .lines()
        .filter(|l| !l.contains("<DataSet"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&path, kept).unwrap();
    for reader in [
        Reader::Analyze,
        Reader::Figures,
        Reader::Compare(true),
        Reader::Resume,
    ] {
        let o = read_with(reader, &dir, &reference);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{reader:?}: {err}");
        let named = match reader {
            Reader::Compare(_) => "share no snapshot time",
            _ => "validation.pvd",
        };
        assert!(err.contains(named), "{reader:?}: {err}");
    }
}

/// A study's `accuracy.csv` as `sphch accuracy` wrote it before the extrapolated-reference and CPU
/// columns (two kernels, three methods): it still draws.
const ACCURACY_CSV: &str =
    "kernel,method,parameter,order,error_c_t50,error_c_t200,energy_error,wall_s,steps
support 3.1,semi-implicit fixed,0.5,1,1.5e-2,3e-2,1e-4,0.2,100
support 3.1,semi-implicit fixed,0.25,1,7.5e-3,1.5e-2,5e-5,0.4,200
support 3.1,semi-implicit adaptive,0.00001,2,1e-3,2e-3,1e-6,0.3,150
support 3.1,explicit (reference),0.001,1,0e0,0e0,0e0,50,200000
support 9.3,semi-implicit fixed,0.5,2,2e-2,4e-2,1e-4,0.5,100
support 9.3,semi-implicit fixed,0.25,2,5e-3,1e-2,2e-5,1.0,200
";

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// `sphch figures` on a study directory whose CSV was mutated: exit 0, or 2 naming the file.
    #[test]
    fn mutated_study_csvs_never_panic(ms in prop::collection::vec(mutation(), 1..4)) {
        let mut text = ACCURACY_CSV.to_string();
        for m in &ms {
            text = apply(&text, m);
        }
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("accuracy.csv"), &text).unwrap();
        let o = common::sphch().arg("figures").arg(dir.path()).output().unwrap();
        let err = check_no_panic(&o)?;
        if o.status.code() == Some(2) {
            prop_assert!(err.contains("accuracy.csv"), "{}", err);
        }
    }
}

#[test]
fn a_study_csv_with_a_short_row_names_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = ACCURACY_CSV.replace("support 9.3,semi-implicit fixed,0.5,2,", "support 9.3,");
    std::fs::write(dir.path().join("accuracy.csv"), text).unwrap();
    let o = common::sphch()
        .arg("figures")
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("accuracy.csv, line 6: "), "{err}");
    // The intact study draws one chart per error column.
    std::fs::write(dir.path().join("accuracy.csv"), ACCURACY_CSV).unwrap();
    let o = common::sphch()
        .arg("figures")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Error against wall time and, for the fixed steps, against Δt; the second kernel's charts
    // carry its name.
    for t in ["50", "200"] {
        for kind in ["t", "dt_t"] {
            for suffix in ["", "_support_9_3"] {
                let name = format!("accuracy_{kind}{t}{suffix}.png");
                assert!(dir.path().join(&name).exists(), "{name}");
            }
        }
    }
}
