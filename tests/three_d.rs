//! Three dimensions against independent references: the kernel's 3D normalisation on the lattice
//! (Σ V W = 1, L x² = 2), the FFT solve against the sparse one, single-mode growth at the rate of
//! the 3D symbol, mass, energy and resume in a 3D run, refusals of what is 2D-only, and a 2D
//! regression against time series recorded with the binary from before 3D support.

mod common;
use common::{scene, sphch};
use sphch::diagnostics::{energy, mass};
use sphch::integrate::{explicit::Explicit, TimeStepper};
use sphch::io::{read_snapshot, PvdCollection};
use sphch::linsolve::fourier_banded::FourierBanded;
use sphch::linsolve::{fft::FftSolver, sparse::Direct, LinearSolver, Multiplier};
use sphch::numbers::sig;
use sphch::operators::summation_density;
use sphch::run::stepper;
use std::f64::consts::PI;
use std::path::Path;
use std::process::Output;

const PERIODIC: &str = "domain.boundary=[\"periodic\",\"periodic\",\"periodic\"]";
const FILM: &str = "domain.boundary=[\"periodic\",\"periodic\",\"free_surface\"]";
const BOX: &str = "domain.boundary=[\"free_surface\",\"free_surface\",\"free_surface\"]";
const SUPPORT: f64 = 3.1;

/// The 3D quintic spline with support 3h, written out here from Morris et al. (1997):
/// W and dW/dr, σ = 1/(120 π h³).
fn quintic(r: f64) -> (f64, f64) {
    let h = SUPPORT / 3.0;
    let q = r / h;
    let p = |x: f64, n: i32| if x > 0.0 { x.powi(n) } else { 0.0 };
    let sigma = 1.0 / (120.0 * PI * h * h * h);
    let w = sigma * (p(3.0 - q, 5) - 6.0 * p(2.0 - q, 5) + 15.0 * p(1.0 - q, 5));
    let dw = -5.0 * sigma / h * (p(3.0 - q, 4) - 6.0 * p(2.0 - q, 4) + 15.0 * p(1.0 - q, 4));
    (w, dw)
}

/// The lattice offsets (unit spacing) inside the support, with their distance.
fn offsets() -> Vec<([f64; 3], f64)> {
    let reach = SUPPORT.ceil() as i32;
    let mut v = vec![];
    for z in -reach..=reach {
        for y in -reach..=reach {
            for x in -reach..=reach {
                let d = [x as f64, y as f64, z as f64];
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if r > 0.0 && r < SUPPORT {
                    v.push((d, r));
                }
            }
        }
    }
    v
}

/// λ(k) = Σ_j 2 V W'(r)/r (1 − cos k·x_j), summed here over the 3D lattice stencil.
fn symbol(k: [f64; 3]) -> f64 {
    offsets()
        .iter()
        .map(|(d, r)| {
            2.0 * quintic(*r).1 / r * (1.0 - (k[0] * d[0] + k[1] * d[1] + k[2] * d[2]).cos())
        })
        .sum()
}

fn max_diff(u: &[f64], v: &[f64]) -> f64 {
    u.iter()
        .zip(v)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn the_3d_kernel_is_normalised_on_the_lattice_and_the_laplacian_of_x2_is_2() {
    // Σ_j V_j W_ij with the self term, by hand and through the scene's neighbour lists.
    let by_hand = quintic(0.0).0 + offsets().iter().map(|(_, r)| quintic(*r).0).sum::<f64>();
    assert!((by_hand - 1.0).abs() < 1e-3, "Σ V W = {by_hand} by hand");
    let s = scene(&["domain.particles=[16,16,16]", PERIODIC]);
    let nl = s.neighbor_list();
    assert_eq!(nl.neighbors(0).len(), offsets().len());
    let rho = summation_density(&nl, &*s.kernel, &vec![1.0; s.len()]);
    assert!(
        rho.iter().all(|r| (r - by_hand).abs() < 1e-12),
        "Σ V W through the scene: {} .. {}",
        rho.iter().cloned().fold(f64::INFINITY, f64::min),
        rho.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
    );
    // ∇²x² = 2 and ∇²(x² + y² + z²) = 6, away from the free surfaces of a 14³ box.
    let s = scene(&["domain.particles=[14,14,14]", BOX]);
    let n = 14.0;
    for (axes, expected) in [
        (&[0][..], 2.0),
        (&[1][..], 2.0),
        (&[2][..], 2.0),
        (&[0, 1, 2][..], 6.0),
    ] {
        let a: Vec<f64> = s
            .positions
            .iter()
            .map(|p| axes.iter().map(|&k| p[k] * p[k]).sum())
            .collect();
        let mut la = vec![0.0; a.len()];
        s.laplacian.apply(&a, &mut la);
        let mut checked = 0;
        for (p, l) in s.positions.iter().zip(&la) {
            if p.iter().all(|&x| x > SUPPORT && x < n - SUPPORT) {
                assert!(
                    (l - expected).abs() < 1e-2 * expected,
                    "axes {axes:?} at {p:?}: L = {l}, expected {expected}"
                );
                checked += 1;
            }
        }
        assert!(checked >= 343, "{checked} interior particles");
    }
}

/// FFT solve, fused images and pseudo-inverse against the sparse direct solve and the CSR
/// product, on a cube, an odd-sized box and the issue's 12 × 12 × 20.
#[test]
fn fft_3d_equals_the_sparse_solve() {
    for counts in [[16, 16, 16], [15, 16, 13], [12, 12, 20]] {
        let particles = format!("domain.particles={counts:?}").replace(' ', "");
        let s = scene(&[particles.as_str(), PERIODIC]);
        let mut fft = FftSolver::lattice(&s.laplacian, &s.stencil, &counts, 1.0);
        exact_against_sparse(&s, &mut fft, &format!("FFT {counts:?}"));
    }
}

/// The Fourier-banded solver of a film (periodic x and y, free z) against the same references,
/// on the issue's 12 × 12 × 20, a cube and an odd-sized film; `auto` picks it for a film.
#[test]
fn fourier_banded_3d_equals_the_sparse_solve() {
    for counts in [[12, 12, 20], [16, 16, 16], [13, 15, 11]] {
        let particles = format!("domain.particles={counts:?}").replace(' ', "");
        let s = scene(&[particles.as_str(), FILM]);
        let mut fb = FourierBanded::film(&s.laplacian, counts).unwrap();
        exact_against_sparse(&s, &mut fb, &format!("Fourier-banded {counts:?}"));
    }
    let s = scene(&[
        "domain.particles=[12,12,20]",
        FILM,
        "time.scheme=\"semi_implicit\"",
    ]);
    let st = stepper(&s, &s.initial_field().unwrap()).unwrap();
    assert!(
        st.describe().contains("fourier-banded"),
        "{}",
        st.describe()
    );
}

/// A 3D lattice periodic in x and y holds its operator as layer stencils: stepping with the FFT
/// (a box) or the Fourier-banded solver (a film) never assembles the sparse matrix, while a
/// sparse solver does, on first use. Its neighbour counts come from the stencils.
#[test]
fn transform_solvers_in_3d_never_assemble_the_matrix() {
    for (boundary, kind, assembles) in [
        (PERIODIC, "auto", false),
        (FILM, "auto", false),
        (FILM, "cg", true),
    ] {
        let solver = format!("solver.kind=\"{kind}\"");
        let s = scene(&[
            "domain.particles=[12,12,14]",
            boundary,
            "time.scheme=\"semi_implicit\"",
            solver.as_str(),
        ]);
        assert!(!s.laplacian.holds_matrix(), "{boundary} built a matrix");
        let free_z = boundary == FILM;
        let (fewest, most) = s.laplacian.neighbour_range();
        assert_eq!(most, offsets().len());
        assert_eq!(fewest < most, free_z, "{boundary}: {fewest}..{most}");
        let mut c = s.initial_field().unwrap();
        let mut st = stepper(&s, &c).unwrap();
        for _ in 0..3 {
            st.step(&mut c, 1e9).unwrap();
        }
        assert_eq!(s.laplacian.holds_matrix(), assembles, "{boundary} {kind}");
    }
}

/// `solver` against the sparse direct solve and the CSR product: solves at two (a, b), the fused
/// images J⁻¹(−L) x, J⁻¹ x, −L x, and the pseudo-inverse (−L)⁺ x of a mean-free x.
fn exact_against_sparse(s: &sphch::scene::Scene, solver: &mut dyn LinearSolver, what: &str) {
    let n = s.len();
    let x: Vec<f64> = (0..n)
        .map(|i| 0.1 * (((i * 7919) % 1013) as f64 / 1013.0 - 0.5))
        .collect();
    let mean = x.iter().sum::<f64>() / n as f64;
    let x: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let mut direct = Direct::new(s.laplacian.matrix()).unwrap();
    for (a, b) in [(0.1 * 10.5, 0.1 * 2.0), (100.0 * 10.5, 100.0 * 2.0)] {
        solver.prepare(a, b).unwrap();
        direct.prepare(a, b).unwrap();
        let rhs: Vec<f64> = x.iter().map(|v| v + 0.4).collect();
        let (mut x1, mut x2) = (vec![0.0; n], vec![0.0; n]);
        let r1 = solver.solve(&rhs, &mut x1).unwrap();
        let r2 = direct.solve(&rhs, &mut x2).unwrap();
        assert!(
            r1.residual < 1e-11 && r2.residual < 1e-11,
            "{what}: residuals {} {}",
            r1.residual,
            r2.residual
        );
        let d = max_diff(&x1, &x2);
        assert!(d < 1e-10, "{what} a = {a}: against sparse {d:e}");
    }
    // Fused images: −L x through CSR, J⁻¹ x and J⁻¹(−L) x through the direct solve.
    let mut kx = vec![0.0; n];
    s.laplacian.apply_csr(&x, &mut kx);
    kx.iter_mut().for_each(|v| *v = -*v);
    let (mut jx, mut jkx) = (vec![0.0; n], vec![0.0; n]);
    direct.solve(&x, &mut jx).unwrap();
    direct.solve(&kx, &mut jkx).unwrap();
    let (mut y1, mut y2) = (vec![0.0; n], vec![0.0; n]);
    assert!(solver.apply_pair(
        &x,
        (Multiplier::SolveMinusLaplacian, &mut y1),
        Some((Multiplier::Solve, &mut y2))
    ));
    assert!(
        max_diff(&y1, &jkx) < 1e-10,
        "J⁻¹K: {:e}",
        max_diff(&y1, &jkx)
    );
    assert!(max_diff(&y2, &jx) < 1e-10, "J⁻¹: {:e}", max_diff(&y2, &jx));
    assert!(solver.apply_pair(
        &x,
        (Multiplier::PseudoInverse, &mut y1),
        Some((Multiplier::MinusLaplacian, &mut y2))
    ));
    assert!(max_diff(&y2, &kx) < 1e-12, "K: {:e}", max_diff(&y2, &kx));
    // (−L)⁺ x is the mean-free y with −L y = x.
    let mut back = vec![0.0; n];
    s.laplacian.apply_csr(&y1, &mut back);
    back.iter_mut().for_each(|v| *v = -*v);
    assert!(
        max_diff(&back, &x) < 1e-10,
        "K K⁺: {:e}",
        max_diff(&back, &x)
    );
    assert!(y1.iter().sum::<f64>().abs() < 1e-10, "K⁺x is mean-free");
    let mut z = vec![0.0; n];
    assert!(solver.pseudo_inverse(&x, &mut z));
    assert!(
        max_diff(&z, &y1) < 1e-13,
        "pseudo_inverse against apply_pair"
    );
}

/// Growth rate of the single mode `m` on the periodic `counts` lattice, explicit Euler to t = 4,
/// and the rate `σ(k) = M λ(k) (f0''(c0) − κ λ(k))` from the symbol summed in this file.
fn growth(counts: [usize; 3], m: [usize; 3]) -> (f64, f64) {
    const C0: f64 = 0.4;
    let particles = format!("domain.particles={counts:?}").replace(' ', "");
    let s = scene(&[particles.as_str(), PERIODIC, "initial.amplitude=0.0"]);
    let k: [f64; 3] = std::array::from_fn(|a| 2.0 * PI * m[a] as f64 / counts[a] as f64);
    // Phase chosen so no mode vanishes on particles at (i + ½).
    let mode: Vec<f64> = s
        .positions
        .iter()
        .map(|p| (0..3).map(|a| k[a] * (p[a] - 0.5)).sum::<f64>().cos())
        .collect();
    let eps = 1e-7;
    let mut c: Vec<f64> = mode.iter().map(|m| C0 + eps * m).collect();
    let amp = |c: &[f64]| c.iter().zip(&mode).map(|(c, m)| (c - C0) * m).sum::<f64>();
    let a0 = amp(&c);
    let t = 4.0;
    let mut ex = Explicit::new(&s, 0.002);
    while ex.time() < t - 1e-9 {
        ex.step(&mut c, f64::INFINITY).unwrap();
    }
    let l = symbol(k);
    let sigma = s.mobility * l * (s.free_energy.d2f(C0) - s.kappa * l);
    ((amp(&c) / a0).ln() / t, sigma)
}

#[test]
fn single_modes_grow_and_decay_at_the_rate_of_the_3d_symbol() {
    // Wavelength 12 ≈ the fastest (11.6) along x and along z; (1, 1, 1) on 12³ (|k| = 0.91)
    // lies beyond the band edge (0.78) and decays; (1, 1, 0) on 14 × 16 × 8 grows slowly.
    for (counts, m, grows) in [
        ([12, 8, 8], [1, 0, 0], true),
        ([8, 8, 12], [0, 0, 1], true),
        ([12, 12, 12], [1, 1, 1], false),
        ([14, 16, 8], [1, 1, 0], true),
    ] {
        let (rate, sigma) = growth(counts, m);
        assert_eq!(sigma > 0.0, grows, "{counts:?} {m:?}: σ = {sigma}");
        assert!(
            (rate / sigma - 1.0).abs() < 0.01,
            "{counts:?} mode {m:?}: measured {rate}, predicted {sigma}"
        );
    }
}

/// The default scheme (auto: adaptive SBDF2 with the FFT) on 16³ through the spinodal
/// decomposition: mass to 1e-12, the free energy never rising.
#[test]
fn a_3d_run_conserves_mass_and_decreases_energy() {
    // The shallow quench on a periodic box (SBDF2, FFT), and a deep one on a film (convex
    // splitting, whose Newton–Krylov solve is preconditioned by the Fourier-banded solver).
    for (keys, t_end, solver) in [
        (vec!["domain.particles=[16,16,16]", PERIODIC], 200.0, "fft"),
        (
            vec!["domain.particles=[12,12,16]", FILM, "model.kbt=0.05"],
            50.0,
            "fourier-banded",
        ),
    ] {
        let s = scene(&keys);
        let mut c = s.initial_field().unwrap();
        let mut st = stepper(&s, &c).unwrap();
        assert!(st.describe().contains(solver), "{}", st.describe());
        let mut lc = vec![0.0; c.len()];
        let m0 = mass(&s, &c);
        let e0 = energy(&s, &c, &mut lc);
        let mut e_prev = e0;
        while st.time() < t_end {
            st.step(&mut c, t_end).unwrap();
            let e = energy(&s, &c, &mut lc);
            assert!(
                e <= e_prev + 1e-12 * e0.abs(),
                "{keys:?}: energy rose from {e_prev} to {e} at t = {}",
                st.time()
            );
            e_prev = e;
            let m = mass(&s, &c);
            assert!(
                ((m - m0) / m0).abs() < 1e-12,
                "{keys:?}: mass {m0} -> {m} at t = {}",
                st.time()
            );
        }
        // It separated: the phases reached the binodal's neighbourhood and the energy fell.
        let (lo, hi) = c
            .iter()
            .fold((1.0f64, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(lo > 0.0 && hi < 1.0, "{keys:?}: left (0, 1): [{lo}, {hi}]");
        assert!(lo < 0.05 && hi > 0.95, "{keys:?}: range [{lo}, {hi}]");
        assert!(e_prev < 0.7 * e0, "{keys:?}: energy {e0} -> {e_prev}");
    }
}

fn run(out: &Path, scene: &str, sets: &[&str]) -> Output {
    let mut cmd = sphch();
    cmd.args(["run", scene, "--quiet", "--out"]).arg(out);
    for s in sets {
        cmd.args(["--set", s]);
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

/// timeseries.csv without the `wall_s` column, as text rows.
fn rows(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap();
    let wall = head.split(',').position(|h| h == "wall_s");
    std::iter::once(head)
        .chain(lines)
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| Some(*i) != wall)
                .map(|(_, v)| v)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

fn final_fields(dir: &Path) -> Vec<(String, Vec<f64>)> {
    let pvd = PvdCollection::load(&dir.join("validation.pvd")).unwrap();
    let last = &pvd.entries().last().unwrap().1;
    read_snapshot(&dir.join(last)).unwrap().1
}

fn validation() -> String {
    format!("{}/configs/validation.toml", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn a_resumed_3d_run_equals_the_uninterrupted_one_bitwise() {
    let dir = tempfile::tempdir().unwrap();
    let (full, half) = (dir.path().join("full"), dir.path().join("half"));
    let base = [
        "domain.particles=[12,12,12]",
        PERIODIC,
        "output.every=8.0",
        "output.vtk_every=32.0",
        "output.vtk_times=[]",
    ];
    let with_end = |t: &'static str| {
        let mut v = base.to_vec();
        v.push(t);
        v
    };
    ok(
        &run(&full, &validation(), &with_end("time.t_end=128.0")),
        "full",
    );
    ok(
        &run(&half, &validation(), &with_end("time.t_end=64.0")),
        "half",
    );
    let mut cmd = sphch();
    let o = cmd
        .args(["resume", "--quiet", "--t-end", "128"])
        .arg(&half)
        .output()
        .unwrap();
    ok(&o, "resume");
    let (a, b) = (
        rows(&full.join("timeseries.csv")),
        rows(&half.join("timeseries.csv")),
    );
    assert_eq!(a, b, "time series");
    assert_eq!(a.len(), 1 + 17);
    // In 3D the interface column is the area of the c = 0.5 isosurface (its known answers are
    // the unit tests of `analysis::isosurface`): the last row's equals the final snapshot's.
    let col = a[0].split(',').position(|h| h == "interface").unwrap();
    let last_area: f64 = a[a.len() - 1].split(',').nth(col).unwrap().parse().unwrap();
    let rd = sphch::io::RunDir::open(&full).unwrap();
    let snap = rd.snapshot(rd.entries().unwrap().len() - 1).unwrap();
    assert_eq!(snap.t, 128.0);
    let area = sphch::analysis::isosurface::isosurface_area(
        snap.field("c").unwrap(),
        [12, 12, 12],
        1.0,
        [true; 3],
        0.5,
    );
    assert!(area.is_finite() && area >= 0.0, "{area}");
    assert!(
        (last_area - area).abs() <= 1e-12 * area.max(1.0),
        "{last_area} against {area}"
    );
    let (fa, fb) = (final_fields(&full), final_fields(&half));
    assert_eq!(fa.len(), 2);
    for ((na, va), (nb, vb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        assert!(va == vb, "final `{na}` differs by {:e}", max_diff(va, vb));
    }
    // The snapshots hold the 3D positions.
    let pvd = PvdCollection::load(&full.join("validation.pvd")).unwrap();
    let (pos, _) = read_snapshot(&full.join(&pvd.entries()[0].1)).unwrap();
    assert_eq!(pos.len(), 12 * 12 * 12);
    assert_eq!(pos[12 * 12 * 11], [0.5, 0.5, 11.5]);
}

/// What does not (yet) work in 3D is refused with exit 2 and a message that names the key and
/// what is valid; `sphch check` reports the 3D quantities.
#[test]
fn three_d_refusals_and_check() {
    let dir = tempfile::tempdir().unwrap();
    let v = validation();
    let refused = |o: Output, needles: &[&str]| {
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{err}");
        for n in needles {
            assert!(err.contains(n), "`{err}` should contain `{n}`");
        }
    };
    let d = dir.path().join("r");
    let o = run(&d, &v, &["domain.particles=[16,16,16,16]"]);
    refused(o, &["domain.particles", "[nx, ny, nz]"]);
    let o = run(&d, &v, &["domain.particles=[16,16,16]"]);
    refused(o, &["domain.boundary", "3"]);
    let o = run(
        &d,
        &v,
        &[
            "domain.particles=[8,8,12]",
            "domain.boundary=[\"free_surface\",\"periodic\",\"free_surface\"]",
            "solver.kind=fourier_banded",
        ],
    );
    refused(
        o,
        &["solver.kind", "fourier_banded", "periodic along x and y"],
    );
    let o = run(
        &d,
        &v,
        &["domain.particles=[8,8,12]", BOX, "solver.kind=fft"],
    );
    refused(o, &["solver.kind", "fully periodic"]);
    // Layers run along the last axis: z_max in 3D, y_max in 2D.
    let membrane = format!("{}/configs/membrane.toml", env!("CARGO_MANIFEST_DIR"));
    let film = "domain.boundary=[\"periodic\",\"periodic\",\"free_surface\"]";
    let o = run(&d, &membrane, &["domain.particles=[8,8,12]", film]);
    refused(o, &["initial.layers[0].y_max", "z_max"]);
    let o = run(
        &d,
        &membrane,
        &["initial.layers=[{ z_max = 150.0, c0 = 0.4 }, { c0 = 0.01 }]"],
    );
    refused(o, &["initial.layers[0].z_max", "y_max"]);
    assert!(!d.exists(), "refusals write nothing");
    // A 3D initial file is headed x,y,z,c.
    let csv = dir.path().join("c.csv");
    std::fs::write(&csv, "x,y,c\n0.5,0.5,0.4\n").unwrap();
    let path = format!("initial.path={:?}", csv.display().to_string());
    let o = run(
        &d,
        &v,
        &[
            "domain.particles=[8,8,8]",
            PERIODIC,
            "initial.kind=file",
            &path,
        ],
    );
    refused(o, &["header is `x,y,c`; expected `x,y,z,c`"]);

    // A layered 3D film runs, its bands along z.
    ok(
        &run(
            &d,
            &membrane,
            &[
                "domain.particles=[8,8,12]",
                film,
                "initial.layers=[{ z_max = 6.0, c0 = 0.4 }, { c0 = 0.01 }]",
                "initial.amplitude=0.0",
                "time.t_end=0.0625",
                "output.every=0.0625",
                "output.vtk_times=[]",
            ],
        ),
        "3D film",
    );
    let pvd = PvdCollection::load(&d.join("membrane.pvd")).unwrap();
    let (pos, data) = read_snapshot(&d.join(&pvd.entries()[0].1)).unwrap();
    for (p, c) in pos.iter().zip(&data[0].1) {
        assert_eq!(*c, if p[2] < 6.0 { 0.4 } else { 0.01 }, "at {p:?}");
    }
    // figures in 3D: the three mid-plane slices per snapshot and, across the free z, the
    // layer profile; the film's mid-plane xz slice is 8 wide and 12 high.
    let o = sphch().arg("figures").arg(&d).output().unwrap();
    ok(&o, "figures");
    for f in [
        "slices_xy.png",
        "slices_xz.png",
        "slices_yz.png",
        "profile.png",
    ] {
        assert_eq!(&std::fs::read(d.join(f)).unwrap()[1..4], b"PNG", "{f}");
    }
    let layers = std::fs::read_to_string(d.join("layers.csv")).unwrap();
    assert!(layers.starts_with("t,z_top_layer,"), "{layers}");

    // check: the sphere's neighbour count, λ_min over the lattice's own wavenumbers, (π, π, π).
    let o = sphch()
        .args([
            "check",
            &v,
            "--set",
            "domain.particles=[16,16,16]",
            "--set",
            PERIODIC,
        ])
        .output()
        .unwrap();
    ok(&o, "check");
    let text = String::from_utf8_lossy(&o.stdout);
    let sphere = 4.0 / 3.0 * PI * SUPPORT.powi(3);
    assert!(
        text.contains(&format!(
            "neighbours per particle {0}..{0}",
            offsets().len()
        )) && text.contains(&format!("sphere holds about {}", sig(sphere))),
        "{text}"
    );
    let mut lmin = 0.0f64;
    for a in 0..=8 {
        for b in 0..=8 {
            for c in 0..=8 {
                let k = [a, b, c].map(|m| 2.0 * PI * m as f64 / 16.0);
                lmin = lmin.min(symbol(k));
            }
        }
    }
    assert!(
        text.contains(&format!("λ_min = {}", sig(lmin))),
        "λ_min {lmin}: {text}"
    );
    let grid = |k: [f64; 3]| {
        let l = symbol(k);
        l * (-1.125 - 2.0 * l)
    };
    let f2 = sphch::model::FreeEnergy::d2f(
        &*common::scene(&["domain.particles=[16,16,16]", PERIODIC]).free_energy,
        0.4,
    );
    assert!((f2 + 1.125).abs() < 1e-3, "f0''(0.4) = {f2}");
    let want = format!("σ(π,π,π) = {}", sig(grid([PI; 3])));
    assert!(text.contains(&want), "`{want}` in {text}");
}

/// A 2D scene gives the time series it gave before 3D support, to the last digit. The fixtures
/// were written by the binary built from commit 5ee45b5 (main before this work) with exactly
/// these arguments (`sphch run CONFIG --out DIR --set ...`, wall_s dropped); see
/// tests/fixtures/regression-2d/README.md.
#[test]
fn two_d_time_series_are_bitwise_those_before_3d() {
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = tempfile::tempdir().unwrap();
    for (case, config, sets) in REGRESSION {
        let out = dir.path().join(case);
        ok(&run(&out, &format!("{root}/configs/{config}"), sets), case);
        let expected =
            rows(&Path::new(root).join(format!("tests/fixtures/regression-2d/{case}.csv")));
        let got = rows(&out.join("timeseries.csv"));
        assert_eq!(got.len(), expected.len(), "{case}: rows");
        for (g, e) in got.iter().zip(&expected) {
            assert_eq!(g, e, "{case}");
        }
    }
}

/// The 2D regression scenes: periodic adaptive SBDF2 (FFT), a layered strip (Fourier-banded),
/// explicit Euler, and convex splitting (FFT pseudo-inverse and fused images).
const REGRESSION: [(&str, &str, &[&str]); 4] = [
    (
        "periodic",
        "validation.toml",
        &[
            "domain.particles=[32,32]",
            "time.t_end=256.0",
            "output.every=16.0",
            "output.vtk_times=[]",
        ],
    ),
    (
        "strip",
        "membrane.toml",
        &[
            "domain.particles=[32,40]",
            "initial.layers=[{ y_max = 20.0, c0 = 0.4 }, { c0 = 0.01 }]",
            "time.t_end=40.0",
            "output.every=4.0",
            "output.vtk_times=[]",
        ],
    ),
    (
        "explicit",
        "validation.toml",
        &[
            "domain.particles=[24,24]",
            "time.scheme=explicit",
            "time.adaptive=false",
            "time.dt=0.015625",
            "time.t_end=4.0",
            "output.every=0.5",
            "output.vtk_times=[]",
        ],
    ),
    (
        "convex",
        "validation.toml",
        &[
            "domain.particles=[24,24]",
            "time.scheme=convex_splitting",
            "time.t_end=64.0",
            "output.every=8.0",
            "output.vtk_times=[]",
        ],
    ),
];
