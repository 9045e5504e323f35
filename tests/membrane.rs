//! `sphch analyze` and `sphch figures` on ternary runs (issue #11, item 6): a small real NIPS run
//! end to end, and the ternary runs `analyze` refuses (exit 2, nothing written).

mod common;
use common::sphch;
use sphch::config;
use sphch::model::ternary_phase_diagram::tie_line_through;
use std::path::Path;

/// A small NIPS scene: a film φ = (0.2, 1e-3) in y < 20 under a non-solvent bath, 32 × 64,
/// periodic in x; snapshots every 100 to t = 400 (about 7 s in release). By t = 400 a dense
/// polymer-rich layer has formed under the top surface (4 rows in this run).
const SCENE: &str = r#"
name = "nips"

[domain]
particles = [32, 64]
spacing = 1.0
boundary = ["periodic", "free_surface"]

[kernel]
kind = "quintic"
support_radius = 3.1

[model]
free_energy = "flory_huggins_ternary"
n_p = 20.0
n_s = 1.0
n_n = 1.0
chi_ps = 0.4
chi_pn = 1.5
chi_sn = 0.5
kappa_p = 1.0
kappa_n = 1.0
mobility_p = 1.0
mobility_n = 1.0

[initial]
kind = "layers"
amplitude = 0.0005
seed = 1

[[initial.layers]]
y_max = 20.0
phi = [0.2, 0.001]

[[initial.layers]]
phi = [0.001, 0.98]

[time]
scheme = "convex_splitting"
order = 2
adaptive = true
tol = 0.000005
dt_initial = 0.01
t_end = 400.0

[output]
every = 10.0
vtk_every = 100.0
"#;

const OUTPUTS: [&str; 2] = ["membrane.csv", "porosity.csv"];

fn table(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn f(v: &str) -> f64 {
    v.parse().unwrap_or_else(|_| panic!("not a number: {v:?}"))
}

#[test]
fn analyze_and_figures_on_a_small_nips_run() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("nips.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let dir = tmp.path().join("run");
    let r = sphch()
        .args(["run", "--quiet", "--out"])
        .arg(&dir)
        .arg(&scene)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));

    let r = sphch().arg("analyze").arg(&dir).output().unwrap();
    let out = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(out.contains("polymer-rich: phi_p >"), "{out}");

    let (header, rows) = table(&dir.join("membrane.csv"));
    assert_eq!(
        header.join(","),
        "t,top_y,film_thickness,skin_thickness,sublayer_porosity,pore_count,pore_mean_area,pore_diameter,percolates,sublayer_percolates,phi_p_rich"
    );
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let ts: Vec<f64> = rows.iter().map(|r| f(&r[0])).collect();
    assert_eq!(ts, [0.0, 100.0, 200.0, 300.0, 400.0]);
    // The threshold: the midpoint of the tie-line through the box's mean composition (the film's
    // own composition is one phase), computed here from the library.
    let cfg = config::parse(SCENE, "test", &[]).unwrap();
    let fe = &cfg.model.ternary().unwrap().free_energy;
    assert!(tie_line_through(fe, [0.2, 0.001]).is_err());
    let mean = [
        (0.2 * 20.0 + 0.001 * 44.0) / 64.0,
        (0.001 * 20.0 + 0.98 * 44.0) / 64.0,
    ];
    let tl = tie_line_through(fe, mean).unwrap();
    let rich = 0.5 * (tl.alpha.p + tl.beta.p);
    for r in &rows {
        assert!((f(&r[col("phi_p_rich")]) - rich).abs() < 1e-9, "{r:?}");
    }
    // t = 0: the 20-row film, homogeneous below the threshold: all pore, no skin, percolating.
    let first = &rows[0];
    assert_eq!(f(&first[col("film_thickness")]), 20.0);
    assert_eq!(f(&first[col("top_y")]), 19.5);
    assert_eq!(f(&first[col("skin_thickness")]), 0.0);
    assert_eq!(f(&first[col("sublayer_porosity")]), 1.0);
    assert_eq!(first[col("pore_count")], "1");
    assert_eq!(f(&first[col("pore_mean_area")]), 640.0);
    assert_eq!(first[col("percolates")], "1");
    // t = 400: a skin has formed and closes the film.
    let last = rows.last().unwrap();
    assert!(f(&last[col("skin_thickness")]) >= 2.0, "{last:?}");
    assert_eq!(last[col("percolates")], "0", "{last:?}");
    assert!(f(&last[col("film_thickness")]) < 20.0, "{last:?}");

    // porosity.csv: one row per film row and snapshot, depth from 0 by the spacing.
    let (header, prows) = table(&dir.join("porosity.csv"));
    assert_eq!(header.join(","), "t,depth,porosity");
    for r in &rows {
        let t = f(&r[0]);
        let depths: Vec<f64> = prows
            .iter()
            .filter(|p| f(&p[0]) == t)
            .map(|p| f(&p[1]))
            .collect();
        let n = f(&r[col("film_thickness")]) as usize;
        assert_eq!(
            depths,
            (0..n).map(|d| d as f64).collect::<Vec<_>>(),
            "t = {t}"
        );
    }
    let skin = f(&last[col("skin_thickness")]) as usize;
    let at_last: Vec<f64> = prows
        .iter()
        .filter(|p| f(&p[0]) == 400.0)
        .map(|p| f(&p[2]))
        .collect();
    assert!(at_last[..skin].iter().all(|&p| p <= 0.1), "{at_last:?}");

    // figures: a series per component and the film's composition path.
    let r = sphch().arg("figures").arg(&dir).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let mut pngs = Vec::new();
    for name in [
        "series_phi_p.png",
        "series_phi_s.png",
        "series_phi_n.png",
        "film_path.png",
    ] {
        let bytes = std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(&bytes[1..4], b"PNG", "{name}");
        pngs.push(bytes);
    }
    assert!(
        pngs[0] != pngs[1] && pngs[1] != pngs[2],
        "three different fields"
    );
    let (header, path) = table(&dir.join("film_path.csv"));
    assert_eq!(header.join(","), "t,phi_p,phi_s,phi_n");
    assert_eq!(path.len(), 5);
    for r in &path {
        let sum: f64 = r[1..].iter().map(|v| f(v)).sum();
        assert!((sum - 1.0).abs() < 1e-12, "{r:?}");
    }
    // At t = 0 the film's mean is band 0's composition (the noise averages to < 1e-4); over the
    // whole box it would be the box's mean.
    let start: Vec<f64> = path[0][1..].iter().map(|v| f(v)).collect();
    for (got, want) in start.iter().zip([0.2, 0.799, 0.001]) {
        assert!((got - want).abs() < 1e-4, "{start:?}");
    }
    // Non-solvent enters the film.
    assert!(f(&path[4][3]) > 0.05, "{:?}", path[4]);
}

/// Write `scene` with `sets` as a run directory's config.toml (the refusals come before any
/// snapshot is read).
fn run_dir(root: &Path, name: &str, scene: &str, sets: &[&str]) -> std::path::PathBuf {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let cfg = config::parse(scene, name, &sets).unwrap();
    let dir = root.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), cfg.to_toml().unwrap()).unwrap();
    dir
}

fn refused(dir: &Path, needles: &[&str]) {
    let r = sphch().arg("analyze").arg(dir).output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    for n in needles {
        assert!(err.contains(n), "message names {n}: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    for f in OUTPUTS {
        assert!(!dir.join(f).exists(), "{f} written");
    }
}

#[test]
fn ternary_runs_that_are_not_a_film_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let periodic = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ternary-periodic.toml");
    let text = std::fs::read_to_string(periodic).unwrap();
    let uniform = run_dir(tmp.path(), "uniform", &text, &[]);
    refused(
        &uniform,
        &[
            "measures the membrane of a film",
            "initial.kind = \"layers\"",
            "uniform_noise",
        ],
    );
    let stripes = run_dir(
        tmp.path(),
        "stripes",
        SCENE,
        &["domain.boundary=[\"periodic\",\"periodic\"]"],
    );
    refused(&stripes, &["free_surface", "periodic"]);
    let one_band = run_dir(
        tmp.path(),
        "one_band",
        SCENE,
        &["initial.layers=[{ phi = [0.2, 1e-3] }]"],
    );
    refused(&one_band, &["one band"]);
    // No χ at all: everything mixes, no tie-line, no phases to tell apart.
    let mixed = run_dir(
        tmp.path(),
        "mixed",
        SCENE,
        &["model.chi_ps=0.0", "model.chi_pn=0.0", "model.chi_sn=0.0"],
    );
    refused(&mixed, &["no tie-line", "no two phases"]);
}
