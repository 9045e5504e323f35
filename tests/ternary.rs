//! The ternary Flory–Huggins model and its phase diagram (issue #11, items 1 and 4), against
//! numbers the code does not make itself: the binary Flory–Huggins binodal, tie-lines and a
//! critical point computed by other methods (tests/fixtures/ternary_tie_lines.py), and the
//! spinodal's defining equation written out here; and the command line on a ternary scene.

mod common;
use common::sphch;
use sphch::model::ternary_phase_diagram::{
    stability, tie_line_through, FamilyEnd, OnePhase, TernaryPhaseDiagram,
};
use sphch::model::{FloryHuggins, FloryHugginsTernary, PhaseDiagram};
use std::path::{Path, PathBuf};

fn model(n: [f64; 3], chi: [f64; 3]) -> FloryHugginsTernary {
    FloryHugginsTernary {
        n_p: n[0],
        n_s: n[1],
        n_n: n[2],
        chi_ps: chi[0],
        chi_pn: chi[1],
        chi_sn: chi[2],
    }
}

/// configs/ternary-periodic.toml.
fn nips() -> FloryHugginsTernary {
    model([20.0, 1.0, 1.0], [0.4, 1.5, 0.5])
}

fn scene_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ternary-periodic.toml")
}

/// The Hessian of f(φ_P, φ_N), written out here from f (not the code's).
fn hessian(fe: &FloryHugginsTernary, p: f64, n: f64) -> [[f64; 2]; 2] {
    let s = 1.0 - p - n;
    let b = fe.chi_pn - fe.chi_ps - fe.chi_sn;
    [
        [
            1.0 / (fe.n_p * p) + 1.0 / (fe.n_s * s) - 2.0 * fe.chi_ps,
            1.0 / (fe.n_s * s) + b,
        ],
        [
            1.0 / (fe.n_s * s) + b,
            1.0 / (fe.n_n * n) + 1.0 / (fe.n_s * s) - 2.0 * fe.chi_sn,
        ],
    ]
}

fn least_eigenvalue(h: [[f64; 2]; 2]) -> f64 {
    let mean = 0.5 * (h[0][0] + h[1][1]);
    mean - (0.5 * (h[0][0] - h[1][1])).hypot(h[0][1])
}

/// The exchange potentials from the three-component partial derivatives, written out here.
fn mu(fe: &FloryHugginsTernary, p: f64, n: f64) -> [f64; 2] {
    mu3(fe, p, 1.0 - p - n, n)
}

/// The same with φ_S given (a tiny φ_S keeps its precision).
fn mu3(fe: &FloryHugginsTernary, p: f64, s: f64, n: f64) -> [f64; 2] {
    let dp = (p.ln() + 1.0) / fe.n_p + fe.chi_ps * s + fe.chi_pn * n;
    let ds = (s.ln() + 1.0) / fe.n_s + fe.chi_ps * p + fe.chi_sn * n;
    let dn = (n.ln() + 1.0) / fe.n_n + fe.chi_pn * p + fe.chi_sn * s;
    [dp - ds, dn - ds]
}

/// (a) With φ_N → 0 the tie-line through a P–S mixture is the binary Flory–Huggins binodal of
/// `model::PhaseDiagram` (N_P = 100, N_S = 1, χ_PS = 0.8: 1.65e-5 and 0.508, issue #10), whatever
/// the non-solvent's parameters; and the traced binodal ends on the P–S edge at the same pair.
#[test]
fn binary_limit_is_the_flory_huggins_binodal() {
    let binary = PhaseDiagram::of(&FloryHuggins {
        kbt: 1.0,
        n1: 100.0,
        n2: 1.0,
        chi: 0.8,
    })
    .unwrap();
    let (a, b) = binary.binodal;
    assert!(
        (a - 1.65e-5).abs() < 5e-7 && (b - 0.508).abs() < 5e-4,
        "{a} {b}"
    );
    for fe in [
        // The binary limit: N the same species as S.
        model([100.0, 1.0, 1.0], [0.8, 0.8, 0.0]),
        // A non-solvent unlike the solvent.
        model([100.0, 1.0, 2.0], [0.8, 1.3, 0.4]),
    ] {
        let tl = tie_line_through(&fe, [0.2, 1e-10]).unwrap();
        assert!(
            (tl.alpha.p - a).abs() < 1e-6 && (tl.beta.p - b).abs() < 1e-6,
            "{fe:?}: {tl:?} vs binary {a}, {b}"
        );
        assert!(tl.alpha.n < 1e-8 && tl.beta.n < 1e-8, "{tl:?}");
    }
    // The family through the P–S two-phase region ends on that edge (component N absent).
    let pd = TernaryPhaseDiagram::of(&model([100.0, 1.0, 1.0], [0.8, 0.8, 0.0]));
    let ends: Vec<_> = pd
        .families
        .iter()
        .flat_map(|f| {
            [
                (f.ends[0], f.tie_lines.first().copied()),
                (f.ends[1], f.tie_lines.last().copied()),
            ]
        })
        .filter(|(e, _)| *e == FamilyEnd::Edge(2))
        .collect();
    assert_eq!(
        ends.len(),
        1,
        "{:?}",
        pd.families.iter().map(|f| f.ends).collect::<Vec<_>>()
    );
    let edge = ends[0].1.unwrap();
    assert!(
        (edge.alpha.p - a).abs() < 1e-6 && (edge.beta.p - b).abs() < 1e-6,
        "{edge:?}"
    );
}

/// (b) Tie-lines against fixtures from tests/fixtures/ternary_tie_lines.py, which solves the
/// common tangent plane by another method: the lower convex hull of f on a 400-division grid
/// (scipy.spatial.ConvexHull) for the start, then scipy's fsolve on the conditions written in the
/// three-component partial derivatives (fsolve residual ≤ 2e-16); the `flory` package
/// (Qiang & Zwicker, multicomponent coexistence by self-consistent iteration) agrees with those
/// ends to 6e-10 and gives the phase volumes checked against the lever rule. The critical point
/// is fsolve on det H = 0 and D³f[v, v, v] = 0 (v the null vector of H) from the same script.
#[test]
fn tie_lines_match_an_independent_common_tangent_plane() {
    struct Case {
        fe: FloryHugginsTernary,
        phi0: [f64; 2],
        alpha: [f64; 2],
        beta: [f64; 2],
        volumes: [f64; 2],
    }
    let cases = [
        // Symmetric in P ↔ N, φ0 off the symmetry line: the tie-line runs at constant φ_S.
        Case {
            fe: model([1.0, 1.0, 1.0], [0.2, 3.0, 0.2]),
            phi0: [0.42, 0.38],
            alpha: [1.365721358376982e-01, 6.634278641623019e-01],
            beta: [6.634278641623015e-01, 1.365721358376985e-01],
            volumes: [0.4620389432786671, 0.5379610567213328],
        },
        // The NIPS scene at its initial composition.
        Case {
            fe: nips(),
            phi0: [0.2, 0.4],
            alpha: [6.4375750781061e-3, 5.36438152716946e-1],
            beta: [4.872286158476271e-01, 1.975384852224858e-01],
            volumes: [0.5974084190746971, 0.40259158092530295],
        },
    ];
    for c in cases {
        let tl = tie_line_through(&c.fe, c.phi0).unwrap();
        let got = [tl.alpha.p, tl.alpha.n, tl.beta.p, tl.beta.n];
        let want = [c.alpha[0], c.alpha[1], c.beta[0], c.beta[1]];
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-9, "{:?}: {got:?} vs {want:?}", c.fe);
        }
        let w = tl.lever(c.phi0);
        assert!(
            (w[0] - c.volumes[0]).abs() < 1e-6 && (w[1] - c.volumes[1]).abs() < 1e-6,
            "{w:?} vs {:?}",
            c.volumes
        );
    }
    let pd = TernaryPhaseDiagram::of(&nips());
    let crit = pd.critical_points();
    assert_eq!(
        crit.len(),
        1,
        "{:?}",
        pd.families.iter().map(|f| f.ends).collect::<Vec<_>>()
    );
    let want = [1.458699824897e-01, 2.841887525824e-01];
    assert!(
        (crit[0][0] - want[0]).abs() < 1e-5 && (crit[0][1] - want[1]).abs() < 1e-5,
        "{:?} vs {want:?}",
        crit[0]
    );
    // Every traced tie-line is an equilibrium, by the potentials written out here.
    let fe = nips();
    let omega = |p: f64, s: f64, n: f64| {
        let m = mu3(&fe, p, s, n);
        let f = p * p.ln() / fe.n_p
            + s * s.ln() / fe.n_s
            + n * n.ln() / fe.n_n
            + fe.chi_ps * p * s
            + fe.chi_pn * p * n
            + fe.chi_sn * s * n;
        f - m[0] * p - m[1] * n
    };
    for tl in pd.tie_lines() {
        let (a, b) = (tl.alpha, tl.beta);
        let (ma, mb) = (mu3(&fe, a.p, a.s, a.n), mu3(&fe, b.p, b.s, b.n));
        assert!(
            (ma[0] - mb[0]).abs() < 1e-9 && (ma[1] - mb[1]).abs() < 1e-9,
            "{tl:?}"
        );
        let d = omega(a.p, a.s, a.n) - omega(b.p, b.s, b.n);
        assert!(d.abs() < 1e-9, "{tl:?}: Δω = {d}");
    }
}

/// Where every pair is immiscible (N = 1, all χ = 3) three phases coexist around the centre:
/// the three two-phase regions end on the sides of a three-phase triangle whose corners are the
/// phases `flory` finds at φ = (⅓, ⅓, ⅓) (tests/fixtures/ternary_tie_lines.py: 0.81091684 of one
/// component, 0.09454158 of each other), and no two-phase tie-line passes through the centre.
#[test]
fn three_phase_triangle_matches_flory() {
    let fe = model([1.0, 1.0, 1.0], [3.0, 3.0, 3.0]);
    assert_eq!(
        tie_line_through(&fe, [1.0 / 3.0, 1.0 / 3.0]).unwrap_err(),
        OnePhase::Unresolved
    );
    let pd = TernaryPhaseDiagram::of(&fe);
    assert_eq!(pd.families.len(), 3);
    let (rich, lean) = (0.81091684, 0.09454158);
    for f in &pd.families {
        let sides: Vec<_> = [
            (f.ends[0], f.tie_lines.first()),
            (f.ends[1], f.tie_lines.last()),
        ]
        .into_iter()
        .filter(|(e, _)| *e == FamilyEnd::ThreePhase)
        .collect();
        assert_eq!(sides.len(), 1, "{:?}", f.ends);
        let side = sides[0].1.unwrap();
        for c in [side.alpha, side.beta] {
            let mut v = [c.p, c.s, c.n];
            v.sort_by(f64::total_cmp);
            assert!(
                (v[2] - rich).abs() < 1e-5
                    && (v[0] - lean).abs() < 1e-5
                    && (v[1] - lean).abs() < 1e-5,
                "{c:?}"
            );
        }
    }
}

/// (c) Points of the spinodal satisfy det H = 0, and a step of 1e-4 across the curve (along the
/// gradient of det H) finds a negative eigenvalue on one side and none on the other.
#[test]
fn spinodal_points_have_a_singular_hessian() {
    let fe = nips();
    let pd = TernaryPhaseDiagram::of(&fe);
    assert!(pd.spinodal.len() > 300, "{}", pd.spinodal.len());
    let det = |p: f64, n: f64| {
        let h = hessian(&fe, p, n);
        h[0][0] * h[1][1] - h[0][1] * h[1][0]
    };
    let mut worst: f64 = 0.0;
    for &[p, n] in &pd.spinodal {
        let d = det(p, n);
        worst = worst.max(d.abs());
        let e = 1e-7;
        let g = [
            (det(p + e, n) - det(p - e, n)) / (2.0 * e),
            (det(p, n + e) - det(p, n - e)) / (2.0 * e),
        ];
        let norm = g[0].hypot(g[1]);
        let step = 1e-4 * p.min(n).min(1.0 - p - n).min(1.0);
        let inside = [p - step * g[0] / norm, n - step * g[1] / norm];
        let outside = [p + step * g[0] / norm, n + step * g[1] / norm];
        assert!(
            least_eigenvalue(hessian(&fe, inside[0], inside[1])) < 0.0,
            "({p}, {n}): no negative eigenvalue just inside"
        );
        assert!(
            least_eigenvalue(hessian(&fe, outside[0], outside[1])) > 0.0,
            "({p}, {n}): a negative eigenvalue just outside"
        );
    }
    assert!(worst < 1e-8, "largest |det H| on the spinodal: {worst:e}");
    // The initial composition of the scene lies inside.
    let st = stability(&fe, [0.2, 0.4]);
    assert!(st.unstable() && st.eigenvalues[0] < -0.28, "{st:?}");
}

fn run_cli(args: &[&str], cwd: &Path) -> std::process::Output {
    sphch().args(args).current_dir(cwd).output().unwrap()
}

fn text(o: &std::process::Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// (d) `sphch check` prints the spinodal test and the tie-line through the initial composition.
#[test]
fn check_prints_the_spinodal_test_and_the_tie_line() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file();
    let o = run_cli(&["check", scene.to_str().unwrap()], dir.path());
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("Hessian eigenvalues -0.2901") && out.contains("UNSTABLE"),
        "{out}"
    );
    assert!(
        out.contains("α (φ_P, φ_N) = (0.006438, 0.5364)")
            && out.contains("β (φ_P, φ_N) = (0.4872, 0.1975)")
            && out.contains("0.5974 of the volume in α"),
        "{out}"
    );
    assert!(
        out.contains("critical point")
            && out.contains("time stepping: convex splitting of the two fields")
            && out.contains("adaptive (tol = 0.000005)")
            && out.contains("memory estimate")
            && !out.contains("thermal noise"),
        "{out}"
    );
    let o = run_cli(
        &[
            "check",
            scene.to_str().unwrap(),
            "--set",
            "model.noise=2e-4",
            "--set",
            "time.adaptive=false",
            "--set",
            "time.order=1",
            "--set",
            "time.dt=1.0",
        ],
        dir.path(),
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("thermal noise: ε = 2e-4 (seed 1)") && out.contains("fixed dt = 1"),
        "{out}"
    );
    // A layered start: each band and the mean, which lies in the two-phase region.
    let o = run_cli(
        &[
            "check",
            scene.to_str().unwrap(),
            "--set",
            "initial.kind=layers",
            "--set",
            "initial.layers=[{ y_max = 50.0, phi = [0.3, 0.05] }, { phi = [0.01, 0.9] }]",
        ],
        dir.path(),
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("band 0 composition") && out.contains("band 1 composition"),
        "{out}"
    );
    assert!(
        out.contains("mean composition (φ_P, φ_N) = (0.1550, 0.4750)"),
        "{out}"
    );
    // Band 0 is one stable phase; band 1 is metastable, inside the binodal; the mean unstable.
    assert_eq!(out.matches("tie-line through it").count(), 2, "{out}");
    assert!(
        out.contains("single phase") && out.contains("metastable"),
        "{out}"
    );
    // The file's constant mobility and the composition-dependent form together: refused.
    let o = run_cli(
        &[
            "check",
            scene.to_str().unwrap(),
            "--set",
            "model.mobility_p=0.1",
            "--set",
            "model.mobility_n=1.0",
        ],
        dir.path(),
    );
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}");
    assert!(
        err.contains("model.mobility") && err.contains("both"),
        "{err}"
    );
}

/// (d) `sphch phase-diagram` writes the three files; the CSVs hold what they say.
#[test]
fn phase_diagram_writes_binodal_spinodal_and_the_triangle() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pd");
    let scene = scene_file();
    let o = run_cli(
        &[
            "phase-diagram",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
    );
    let (stdout, err) = text(&o);
    assert!(o.status.success(), "{err}");
    for f in ["binodal.csv", "spinodal.csv", "phase-diagram.png"] {
        assert!(stdout.contains(f), "{stdout}");
        assert!(out.join(f).is_file(), "{f}");
    }
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["binodal.csv", "phase-diagram.png", "spinodal.csv"]);
    let png = std::fs::read(out.join("phase-diagram.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    let fe = nips();
    let read = |f: &str, header: &str| -> Vec<Vec<f64>> {
        let t = std::fs::read_to_string(out.join(f)).unwrap();
        let mut lines = t.lines();
        assert_eq!(lines.next(), Some(header));
        lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let binodal = read("binodal.csv", "phi_p_a,phi_n_a,phi_p_b,phi_n_b");
    assert!(binodal.len() > 40, "{}", binodal.len());
    for r in &binodal {
        // (1 − φ_P − φ_N from the file loses the precision of a φ_S below 1e-6.)
        if 1.0 - r[0] - r[1] < 1e-6 || 1.0 - r[2] - r[3] < 1e-6 {
            continue;
        }
        let (ma, mb) = (mu(&fe, r[0], r[1]), mu(&fe, r[2], r[3]));
        assert!(
            (ma[0] - mb[0]).abs() < 1e-8 && (ma[1] - mb[1]).abs() < 1e-8,
            "{r:?}"
        );
    }
    let spinodal = read("spinodal.csv", "phi_p,phi_n");
    assert!(spinodal.len() > 300);
    for r in &spinodal {
        let h = hessian(&fe, r[0], r[1]);
        let d = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        assert!(d.abs() < 1e-8, "{r:?}: det H = {d:e}");
    }
}

/// (d) Bad input exits 2 naming the key, and writes nothing.
#[test]
fn bad_ternary_input_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file();
    let out = dir.path().join("pd");
    let refused = |set: &[&str], key: &str| {
        let mut args = vec![
            "phase-diagram",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        for s in set {
            args.extend(["--set", s]);
        }
        let o = run_cli(&args, dir.path());
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{set:?}: {err}");
        assert!(err.contains(key), "{set:?}: expected `{key}` in {err}");
        assert!(!out.exists(), "{set:?} wrote {}", out.display());
        err
    };
    let err = refused(&["initial.phi=[0.7, 0.4]"], "initial.phi");
    assert!(err.contains("strictly inside the simplex"), "{err}");
    refused(&["initial.phi=[0.0, 0.4]"], "initial.phi");
    refused(&["initial.phi=[0.3, -0.1]"], "initial.phi");
    refused(&["initial.phi=[0.5, 0.5]"], "initial.phi");
    refused(&["initial.phi=[0.2, 0.4, 0.1]"], "initial.phi");
    refused(&["initial.c0=0.4"], "initial.c0");
    refused(&["initial.amplitude=0.2"], "initial.phi");
    refused(
        &[
            "initial.kind=layers",
            "initial.layers=[{ y_max = 50.0, phi = [0.2, 0.4] }, { phi = [1e-3, 0.999] }]",
        ],
        "initial.layers[1].phi",
    );
    // A band's own amplitude: checked against its band, and never negative.
    let film_noise = |amp: &str| {
        format!("initial.layers=[{{ y_max = 50.0, phi = [0.2, 0.01], amplitude = {amp} }}, {{ phi = [0.006, 0.98] }}]")
    };
    let err = refused(
        &["initial.kind=layers", &film_noise("0.02")],
        "initial.layers[0].phi",
    );
    assert!(err.contains("0.02"), "{err}");
    refused(
        &["initial.kind=layers", &film_noise("-1e-3")],
        "initial.layers[0].amplitude",
    );
    let err = refused(&["model.n_p=0"], "model.n_p");
    assert!(err.contains("> 0"), "{err}");
    refused(&["model.n_n=-1"], "model.n_n");
    refused(&["model.chi_sn=nan"], "model.chi_sn");
    refused(&["model.chi_pn=inf"], "model.chi_pn");
    refused(&["model.kappa_p=0"], "model.kappa_p");
    refused(
        &["model.mobility=[[1.0, 2.0], [2.0, 1.0]]"],
        "model.mobility",
    );
    refused(
        &["model.mobility=[[1.0, 0.1], [0.2, 1.0]]"],
        "model.mobility",
    );
    refused(&["model.mobility=-1"], "model.mobility");
    refused(&["model.mobility=[1.0, 2.0]"], "model.mobility");
    refused(&["model.mobility_p=0.1"], "model.mobility_p");
    // A missing χ.
    let text_scene = std::fs::read_to_string(&scene)
        .unwrap()
        .replace("chi_pn = 1.5\n", "");
    let file = dir.path().join("no-chi.toml");
    std::fs::write(&file, text_scene).unwrap();
    let o = run_cli(
        &[
            "phase-diagram",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
    );
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("model.chi_pn") && err.contains("required"),
        "{err}"
    );
    assert!(!out.exists());
    // Negative χ is physical; a PSD mobility matrix and the composition-dependent form parse.
    for set in [
        vec!["model.chi_ps=-0.2"],
        vec!["model.mobility=[[1.0, 0.5], [0.5, 1.0]]"],
        vec!["model.mobility_p=0.1", "model.mobility_n=1.0"],
    ] {
        let mut args = vec!["check", scene.to_str().unwrap()];
        for s in &set {
            args.extend(["--set", s]);
        }
        if set[0].starts_with("model.mobility_p") {
            // The file's constant `mobility` must go for the other form: replace the scene.
            let t = std::fs::read_to_string(&scene)
                .unwrap()
                .replace("mobility = 1.0\n", "");
            std::fs::write(dir.path().join("comp.toml"), t).unwrap();
            args[1] = "comp.toml";
        }
        let o = run_cli(&args, dir.path());
        let (stdout, err) = text(&o);
        assert!(o.status.success(), "{set:?}: {err}");
        if set[0].starts_with("model.mobility_p") {
            assert!(
                stdout.contains("composition-dependent, m_P = 0.1"),
                "{stdout}"
            );
        }
    }
    // A binary scene has no ternary diagram.
    let o = run_cli(
        &[
            "phase-diagram",
            "--out",
            out.to_str().unwrap(),
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("configs/validation.toml")
                .to_str()
                .unwrap(),
        ],
        dir.path(),
    );
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("model.free_energy"), "{err}");
    assert!(!out.exists());
}

/// (d) `sphch run` on a ternary scene writes its own columns and arrays; a scheme that cannot hold
/// the simplex is refused with exit 2 before anything is written.
#[test]
fn run_writes_the_ternary_columns_and_refuses_the_stabilised_schemes() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file();
    let out = dir.path().join("run");
    let args = |extra: &[&str]| {
        let mut v = vec![
            "run".to_string(),
            scene.to_str().unwrap().to_string(),
            "--quiet".into(),
            "--out".into(),
            out.to_str().unwrap().to_string(),
        ];
        for s in [
            "domain.particles=[24,24]",
            "time.t_end=10",
            "output.every=5",
        ]
        .iter()
        .chain(extra)
        {
            v.push("--set".into());
            v.push(s.to_string());
        }
        v
    };
    let run = |extra: &[&str]| {
        let a = args(extra);
        let refs: Vec<&str> = a.iter().map(String::as_str).collect();
        run_cli(&refs, dir.path())
    };
    for scheme in [
        &["time.scheme=explicit", "time.dt=0.001"][..],
        &["time.scheme=semi_implicit"][..],
    ] {
        let o = run(scheme);
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("time.scheme") && err.contains("convex_splitting"),
            "{err}"
        );
        assert!(!out.exists(), "{scheme:?} wrote a run directory");
    }
    // Thermal noise: never negative, and only with fixed steps of order 1.
    for (sets, want) in [
        (&["model.noise=-1e-4"][..], "must be >= 0"),
        (
            &["model.noise_cap=-3.0"][..],
            "`model.noise_cap` = -3: must be >= 0",
        ),
        (&["model.noise_cap=nan"][..], "`model.noise_cap` = NaN"),
        (&["model.noise=1e-4"][..], "time.adaptive = false"),
        (
            &["model.noise=1e-4", "time.adaptive=false", "time.dt=1.0"][..],
            "time.order = 1",
        ),
    ] {
        let o = run(sets);
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert!(err.contains("model.noise") && err.contains(want), "{err}");
        assert!(!out.exists(), "{sets:?} wrote a run directory");
    }
    let o = run(&["output.vtk_times=[]"]);
    let (_, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert_eq!(
        csv.lines().next().unwrap(),
        "step,t,dt,energy,mass_p,mass_n,phi_p_min,phi_p_max,phi_n_min,phi_n_max,phi_s_min,wall_s,rejected,solver_iterations,newton_iterations"
    );
    assert_eq!(csv.lines().count(), 4, "{csv}");
    let (points, data) =
        sphch::io::read_snapshot(&out.join("ternary-periodic_000001.vti")).unwrap();
    let names: Vec<&str> = data.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["phi_p", "phi_s", "phi_n", "mu_p", "mu_n"]);
    for i in 0..points.len() {
        let sum = data[0].1[i] + data[1].1[i] + data[2].1[i];
        assert!((sum - 1.0).abs() < 1e-15, "fractions sum to {sum}");
    }
}

/// A band's own `amplitude` replaces `initial.amplitude` there: the film takes 9e-3, the bath
/// (φ_S = 0.014) keeps 1e-3, and the band without one the scene's.
#[test]
fn a_band_takes_its_own_noise_amplitude() {
    let overrides: Vec<String> = [
        "initial.kind=layers",
        "initial.amplitude=1e-3",
        "initial.layers=[{ y_max = 40.0, phi = [0.2, 0.01], amplitude = 9e-3 }, { phi = [0.006, 0.98] }]",
        "domain.particles=[64, 100]",
        "domain.boundary=[\"periodic\", \"free_surface\"]",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let text = std::fs::read_to_string(scene_file()).unwrap();
    let cfg = sphch::config::parse(&text, "ternary-periodic", &overrides).unwrap();
    let s = sphch::scene::TernaryScene::build(cfg).unwrap();
    let phi = s.initial_field().unwrap();
    let n = s.len();
    // Largest deviation from the band's composition, per band and field.
    let mut dev = [[0.0f64; 2]; 2];
    for i in 0..n {
        let band = usize::from(s.positions[i][1] >= 40.0);
        let nominal = [[0.2, 0.01], [0.006, 0.98]][band];
        for f in 0..2 {
            dev[band][f] = dev[band][f].max((phi[f * n + i] - nominal[f]).abs());
        }
    }
    for f in 0..2 {
        assert!(dev[0][f] > 8.5e-3 && dev[0][f] <= 9e-3, "film {f}: {dev:?}");
        assert!(dev[1][f] > 0.9e-3 && dev[1][f] <= 1e-3, "bath {f}: {dev:?}");
    }
}
