//! `sphch analyze RUN_DIR` as a user meets it: the outputs and their columns and keys on a small
//! synthetic run directory, and refusals with exit code 2 and nothing written.

mod common;
use common::{config, sphch};
use sphch::io::{write_vtu, PvdCollection};
use std::path::Path;

const N: usize = 64;

/// A run directory with the validation scene at 64 × 64 and snapshots of periodic tanh stripes
/// with `m` periods at time `t` (plus a uniform field at t = 0), written as `sphch run` writes them.
fn synthetic_run(dir: &Path, snapshots: &[(f64, usize)]) {
    synthetic_run_on(dir, &[N, N], &[], 1, snapshots);
}

/// The same on a lattice of `n` (2 or 3 axes, cubic), the scene's keys overridden by `set`, the
/// stripes varying along `axis`.
fn synthetic_run_on(
    dir: &Path,
    n: &[usize],
    set: &[&str],
    axis: usize,
    snapshots: &[(f64, usize)],
) {
    std::fs::create_dir_all(dir).unwrap();
    let particles = format!("domain.particles={n:?}");
    let mut keys = vec![particles.as_str()];
    keys.extend_from_slice(set);
    let cfg = config(&keys);
    std::fs::write(dir.join("config.toml"), cfg.to_toml().unwrap()).unwrap();
    let mut pvd = PvdCollection::new(dir.join(format!("{}.pvd", cfg.name)));
    let total: usize = n.iter().product();
    let points: Vec<[f64; 3]> = (0..total)
        .map(|k| {
            let mut p = [0.0; 3];
            let mut rest = k;
            for (a, &len) in n.iter().enumerate() {
                p[a] = (rest % len) as f64 + 0.5;
                rest /= len;
            }
            p
        })
        .collect();
    for (i, &(t, m)) in snapshots.iter().enumerate() {
        let c: Vec<f64> = points
            .iter()
            .map(|p| {
                if m == 0 {
                    0.4
                } else {
                    let phase = 2.0 * std::f64::consts::PI * m as f64 * p[axis] / n[axis] as f64;
                    0.5 + 0.49 * (3.0 * phase.sin()).tanh()
                }
            })
            .collect();
        let file = format!("{}_{i:06}.vtu", cfg.name);
        write_vtu(&dir.join(&file), &points, &[("c", &c), ("mu", &c)]).unwrap();
        pvd.add(t, &file).unwrap();
    }
}

/// A numeric CSV: its header and its rows.
fn read_table(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (head, rows)
}

fn outputs(dir: &Path) -> Vec<bool> {
    [
        "coarsening.csv",
        "coarsening.json",
        "coarsening.png",
        "coarsening_slope.png",
    ]
    .iter()
    .map(|f| dir.join(f).exists())
    .collect()
}

#[test]
fn analyze_writes_csv_json_and_png() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    // Stripe periods 64/8 = 8 .. 64/4 = 16 = ¼ of the box: all inside the range rule's limit.
    synthetic_run(&dir, &STRIPES);
    let r = sphch().arg("analyze").arg(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    let out = String::from_utf8_lossy(&r.stdout);
    assert!(out.contains("exponent"), "{out}");
    assert_eq!(outputs(&dir), [true; 4]);

    let (head, rows) = read_table(&dir.join("coarsening.csv"));
    assert_eq!(head, ["t", "omega_canny", "omega_contour", "length_sk"]);
    assert_eq!(rows.len(), 6);
    assert_eq!(rows[0][..3], [0.0, 0.0, 0.0], "uniform field: no interface");
    // m stripes across a periodic box: 2m straight interfaces of length 64 each.
    for (row, m) in rows[1..].iter().zip([8.0, 7.0, 6.0, 5.0, 4.0]) {
        let exact = 2.0 * m * N as f64;
        assert!((row[1] - exact).abs() <= 0.02 * exact, "Canny {row:?}");
        assert!((row[2] - exact).abs() <= 1e-6 * exact, "contour {row:?}");
        assert!(
            row[3] > 0.0 && row[3] <= N as f64 / m + 1e-9,
            "length {row:?}"
        );
    }

    let json = std::fs::read_to_string(dir.join("coarsening.json")).unwrap();
    for key in [
        "\"exponent\"",
        "\"exponent_ci\"",
        "\"t_min\"",
        "\"t_max\"",
        "\"method\"",
        "\"range_rule\"",
        "\"local_exponents\"",
    ] {
        assert!(json.contains(key), "{key} in {json}");
    }
    // Ω = 2·64·m against t = 100·2^j with m = 8..4: t_min = 100, t_max = 1600.
    assert!(json.contains("\"t_min\": 100.0"), "{json}");
    assert!(json.contains("\"t_max\": 1600.0"), "{json}");
    let png = std::fs::read(dir.join("coarsening.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // No temporary files left behind.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name();
        assert!(!name.to_string_lossy().ends_with(".tmp"), "{name:?}");
    }
}

/// Snapshots `(t, m)`: a uniform start, then stripes of 8 down to 4 periods at t = 100 · 2^j.
const STRIPES: [(f64, usize); 6] = [
    (0.0, 0),
    (100.0, 8),
    (200.0, 7),
    (400.0, 6),
    (800.0, 5),
    (1600.0, 4),
];

/// The least-squares slope of `(x, y)` points, computed here independently of the code's fit.
fn least_squares_slope(pts: &[(f64, f64)]) -> f64 {
    let k = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / k,
        pts.iter().map(|p| p.1).sum::<f64>() / k,
    );
    pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
}

/// 3D: the coarsening fit on the isosurface area, with the same files as in 2D. Stripes of m
/// periods along z on a periodic 32³ lattice have 2m planes of 32 × 32, whose area marching
/// tetrahedra give exactly.
#[test]
fn analyze_fits_the_isosurface_area_in_3d() {
    const L: usize = 32;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run3d");
    let periodic = "domain.boundary=[\"periodic\",\"periodic\",\"periodic\"]";
    synthetic_run_on(&dir, &[L, L, L], &[periodic], 2, &STRIPES);
    let r = sphch().arg("analyze").arg(&dir).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(outputs(&dir), [true; 4]);
    assert!(
        !dir.join("percolation.csv").exists(),
        "no free axis, no film"
    );

    let (head, rows) = read_table(&dir.join("coarsening.csv"));
    assert_eq!(head, ["t", "omega_canny", "omega_contour", "length_sk"]);
    assert_eq!(rows.len(), 6);
    assert_eq!(rows[0][2], 0.0, "uniform field: no interface");
    let mut pts = Vec::new();
    for (row, m) in rows[1..].iter().zip([8.0, 7.0, 6.0, 5.0, 4.0]) {
        assert!(row[1].is_nan(), "no Canny in 3D: {row:?}");
        let exact = 2.0 * m * (L * L) as f64;
        assert!((row[2] - exact).abs() <= 1e-9 * exact, "area {row:?}");
        assert!(
            row[3] > 0.0 && row[3] <= L as f64 / m + 1e-9,
            "length {row:?}"
        );
        pts.push((row[0].ln(), exact.ln()));
    }
    let slope = least_squares_slope(&pts);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("coarsening.json")).unwrap())
            .unwrap();
    assert_eq!(json["omega"], "isosurface_area");
    assert!(json["canny"].is_null());
    assert_eq!(json["t_min"], 100.0);
    assert_eq!(json["t_max"], 1600.0);
    let a = json["exponent"].as_f64().unwrap();
    assert!((a - slope).abs() < 1e-9, "exponent {a}, slope {slope}");
    assert_eq!(json["run"]["particles"], serde_json::json!([L, L, L]));
    for f in ["coarsening.png", "coarsening_slope.png"] {
        assert_eq!(&std::fs::read(dir.join(f)).unwrap()[1..4], b"PNG");
    }
}

/// `analyze` on the snapshots of a real 20³ run (about 1 s): it succeeds, writes the same files
/// as in 2D, each snapshot's Ω is the `interface` column the run recorded at that t, and the
/// exponent is the least-squares slope of ln Ω against ln t over the range it reports. The run is
/// the early smoothing of c0 = 0.5 noise, not coarsening (a 3D box holds a coarsening range only
/// from about 4 × 12 = 48 spacings a side, too slow for a test), so only the pipeline is checked.
#[test]
fn analyze_succeeds_on_a_small_3d_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let r = sphch()
        .args(["run", "--quiet", "--out"])
        .arg(&dir)
        .args([
            "--set",
            "domain.particles=[20,20,20]",
            "--set",
            "domain.boundary=[\"periodic\",\"periodic\",\"periodic\"]",
            "--set",
            "initial.c0=0.5",
            "--set",
            "initial.amplitude=0.05",
            "--set",
            "time.t_end=0.16",
            "--set",
            "output.every=0.01",
            "--set",
            "output.vtk_times=[0.01,0.02,0.04,0.08]",
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = sphch().arg("analyze").arg(&dir).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(outputs(&dir), [true; 4]);

    let (_, coarsening) = read_table(&dir.join("coarsening.csv"));
    let (head, series) = read_table(&dir.join("timeseries.csv"));
    let col = |h: &str| head.iter().position(|x| x == h).unwrap();
    assert_eq!(coarsening.len(), 6);
    for row in &coarsening {
        let rec = series.iter().find(|s| s[col("t")] == row[0]).unwrap();
        assert_eq!(row[2], rec[col("interface")], "t = {}", row[0]);
        assert!(row[1].is_nan() && row[2] > 0.0, "{row:?}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("coarsening.json")).unwrap())
            .unwrap();
    let (t0, t1) = (
        json["t_min"].as_f64().unwrap(),
        json["t_max"].as_f64().unwrap(),
    );
    let pts: Vec<(f64, f64)> = coarsening
        .iter()
        .filter(|r| r[0] >= t0 && r[0] <= t1)
        .map(|r| (r[0].ln(), r[2].ln()))
        .collect();
    assert!(pts.len() >= 3 && json["n_points"] == pts.len(), "{json}");
    let slope = least_squares_slope(&pts);
    let a = json["exponent"].as_f64().unwrap();
    assert!((a - slope).abs() < 1e-9, "exponent {a}, slope {slope}");
}

/// With a free last axis (a film), `percolation.csv` says which phase joins the two faces:
/// stripes across the film (varying along x) give slabs of both phases from face to face, stripes
/// along it (varying along z) give closed layers that block both.
#[test]
fn analyze_reports_percolation_through_a_3d_film() {
    const L: usize = 32;
    let tmp = tempfile::tempdir().unwrap();
    let film = "domain.boundary=[\"periodic\",\"periodic\",\"free_surface\"]";
    for (axis, spans) in [(0, "1,1"), (2, "0,0")] {
        let dir = tmp.path().join(format!("film{axis}"));
        synthetic_run_on(&dir, &[L, L, L], &[film], axis, &STRIPES);
        let r = sphch().arg("analyze").arg(&dir).output().unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let csv = std::fs::read_to_string(dir.join("percolation.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "t,film_top,rich_spans,lean_spans");
        assert_eq!(lines.len(), 7);
        // t = 0 is uniform c = 0.4: the lean phase fills the box, the film is the whole box.
        assert_eq!(lines[1], "0.0,31.5,0,1");
        for l in &lines[2..] {
            assert!(l.ends_with(&format!(",31.5,{spans}")), "axis {axis}: {l}");
        }
    }
}

fn refused(dir: &Path, needle: &str) {
    let r = sphch().arg("analyze").arg(dir).output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains(needle), "message names {needle}: {err}");
    assert_eq!(outputs(dir), [false; 4], "nothing written");
}

#[test]
fn bad_run_directories_are_refused_with_nothing_written() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nowhere");
    refused(&missing, "nowhere");
    assert!(!missing.exists());

    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    refused(&empty, "config.toml");

    // A scene but no snapshot collection.
    let nopvd = tmp.path().join("nopvd");
    synthetic_run(&nopvd, &[]);
    refused(&nopvd, "validation.pvd");

    // Only two snapshots after t = 0: too few for a fit.
    let few = tmp.path().join("few");
    synthetic_run(&few, &[(0.0, 0), (100.0, 8), (200.0, 6)]);
    refused(&few, "at least 3");

    // A snapshot listed but missing.
    let gone = tmp.path().join("gone");
    synthetic_run(&gone, &[(0.0, 0), (100.0, 8), (200.0, 7), (400.0, 6)]);
    std::fs::remove_file(gone.join("validation_000002.vtu")).unwrap();
    refused(&gone, "validation_000002.vtu");
}

/// The coarsening study behind `results/coarsening/` (256 × 256 to t = 20 000, about 5 min on an
/// idle 2-core machine): run `configs/coarsening.toml`, analyze it, and check the recorded
/// finding, a fitted exponent between −0.36 and −0.25 over at least two decades.
#[test]
#[ignore]
fn coarsening_study_256() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let root = env!("CARGO_MANIFEST_DIR");
    let r = sphch()
        .args(["run", "--quiet", "--out"])
        .arg(&dir)
        .arg(Path::new(root).join("configs/coarsening.toml"))
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = sphch().arg("analyze").arg(&dir).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let json = std::fs::read_to_string(dir.join("coarsening.json")).unwrap();
    let num = |key: &str| -> f64 {
        let at = json.find(&format!("\"{key}\": ")).expect(key) + key.len() + 4;
        let end = json[at..].find([',', '\n']).unwrap();
        json[at..at + end].trim().parse().unwrap()
    };
    let (a, decades) = (num("exponent"), num("decades"));
    println!("exponent {a}, decades {decades}");
    assert!((-0.36..=-0.25).contains(&a), "exponent {a}");
    assert!(decades >= 2.0, "decades {decades}");
}
