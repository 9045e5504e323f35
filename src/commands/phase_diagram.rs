//! `sphch phase-diagram SCENE --out DIR`: the ternary phase diagram of a scene's model, as
//! `binodal.csv` (tie-line ends), `spinodal.csv` (points with det H = 0) and
//! `phase-diagram.png` (the triangle with binodal, spinodal, tie-lines, critical points and the
//! scene's initial compositions). Also the scene's initial compositions, which `sphch check`
//! reports on.

use crate::bad_input;
use crate::config::{InitialConfig, SceneConfig, TernaryModel};
use crate::error::Result;
use crate::io::write_atomic;
use crate::model::ternary_phase_diagram::{FamilyEnd, TernaryPhaseDiagram};
use crate::model::{Composition, TieLine};
use std::path::{Path, PathBuf};

/// The files `phase-diagram` writes into DIR.
pub const FILES: [&str; 3] = ["binodal.csv", "spinodal.csv", "phase-diagram.png"];

/// The ternary model of a scene, or the refusal naming the key.
pub(crate) fn ternary_model<'a>(cfg: &'a SceneConfig, what: &str) -> Result<&'a TernaryModel> {
    cfg.model.ternary().ok_or_else(|| {
        bad_input!(
            "key `model.free_energy`: {what} needs the ternary model, `model.free_energy = \"flory_huggins_ternary\"`; for a binary free energy `sphch check` prints the binodal and spinodal"
        )
    })
}

/// A scene's initial compositions (φ_P, φ_N), each with a label: the uniform one, or every band
/// and the box's mean, or the mean of an initial file. The last one is the overall mean.
pub fn initial_compositions(cfg: &SceneConfig) -> Result<Vec<(String, [f64; 2])>> {
    match &cfg.initial {
        InitialConfig::TernaryUniformNoise(u) => Ok(vec![("initial".to_string(), u.phi)]),
        InitialConfig::TernaryLayers(l) => {
            // The mean over the particles, band by band (particles at (j + ½)·spacing).
            let d = &cfg.domain;
            let axis = d.dim() - 1;
            let rows = d.particles[axis];
            let mut count = vec![0usize; l.layers.len()];
            for j in 0..rows {
                let y = (j as f64 + 0.5) * d.spacing;
                count[l.band_index(y)] += 1;
            }
            let mut out: Vec<(String, [f64; 2])> = l
                .layers
                .iter()
                .enumerate()
                .map(|(k, b)| (format!("band {k}"), b.phi))
                .collect();
            let mut mean = [0.0; 2];
            for (b, &c) in l.layers.iter().zip(&count) {
                mean[0] += b.phi[0] * c as f64 / rows as f64;
                mean[1] += b.phi[1] * c as f64 / rows as f64;
            }
            out.push(("mean".to_string(), mean));
            Ok(out)
        }
        InitialConfig::TernaryRings(g) => {
            // The mean over the particles, each weighted by its volume.
            let lattice = cfg.domain.lattice();
            let set = crate::particle_set::place(&cfg.domain, &lattice)?;
            let c = cfg.domain.centre();
            let (mut mean, mut total) = ([0.0; 2], 0.0);
            for (x, v) in set.positions.iter().zip(&set.volume) {
                let r = ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2)).sqrt();
                let phi = g.rings[g.index_at(r)].phi;
                mean[0] += v * phi[0];
                mean[1] += v * phi[1];
                total += v;
            }
            let mut out: Vec<(String, [f64; 2])> = g
                .rings
                .iter()
                .enumerate()
                .map(|(k, b)| (format!("region {k}"), b.phi))
                .collect();
            out.push(("mean".to_string(), [mean[0] / total, mean[1] / total]));
            Ok(out)
        }
        InitialConfig::File(f) => {
            let lattice = cfg.domain.lattice();
            let set;
            let sites = if cfg.domain.is_lattice() {
                crate::scene::Sites::Lattice(&lattice)
            } else {
                set = crate::particle_set::place(&cfg.domain, &lattice)?;
                crate::scene::Sites::points(&lattice, &set.positions)
            };
            let [p, n] = crate::scene::read_ternary_csv(&f.path, &sites)?;
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            Ok(vec![("file mean".to_string(), [mean(&p), mean(&n)])])
        }
        _ => Err(bad_input!(
            "initial: a ternary scene takes `phi = [φ_P, φ_N]` compositions"
        )),
    }
}

/// Every tie-line of the diagram, thinned so that consecutive rows differ by at least `step`
/// in some fraction (the continuation crowds its steps where the ends approach an edge); the
/// first and last of each family are kept.
fn rows(pd: &TernaryPhaseDiagram, step: f64) -> Vec<TieLine> {
    let mut out = Vec::new();
    for f in &pd.families {
        let mut last: Option<TieLine> = None;
        for (k, tl) in f.tie_lines.iter().enumerate() {
            let keep = match last {
                None => true,
                Some(l) => {
                    let moved = [
                        tl.alpha.p - l.alpha.p,
                        tl.alpha.n - l.alpha.n,
                        tl.beta.p - l.beta.p,
                        tl.beta.n - l.beta.n,
                    ]
                    .iter()
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                    moved >= step || k + 1 == f.tie_lines.len()
                }
            };
            if keep {
                out.push(*tl);
                last = Some(*tl);
            }
        }
    }
    out
}

/// `binodal.csv`: one tie-line a row, `phi_p_a,phi_n_a,phi_p_b,phi_n_b` (α the polymer-lean
/// end), family after family, in order along the binodal.
pub fn binodal_csv(pd: &TernaryPhaseDiagram) -> String {
    let mut s = String::from("phi_p_a,phi_n_a,phi_p_b,phi_n_b\n");
    for tl in rows(pd, 1e-4) {
        s.push_str(&format!(
            "{:e},{:e},{:e},{:e}\n",
            tl.alpha.p, tl.alpha.n, tl.beta.p, tl.beta.n
        ));
    }
    s
}

/// `spinodal.csv`: `phi_p,phi_n`, ordered by angle about the points' centroid.
pub fn spinodal_csv(pd: &TernaryPhaseDiagram) -> String {
    let mut pts = pd.spinodal.clone();
    if !pts.is_empty() {
        let c = pts
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        let c = [c[0] / pts.len() as f64, c[1] / pts.len() as f64];
        pts.sort_by(|a, b| {
            let t = |p: &[f64; 2]| (p[0] - c[0]).atan2(p[1] - c[1]);
            t(a).total_cmp(&t(b))
        });
    }
    let mut s = String::from("phi_p,phi_n\n");
    for p in pts {
        s.push_str(&format!("{:e},{:e}\n", p[0], p[1]));
    }
    s
}

/// About `count` tie-lines spread evenly along the binodal (by the distance their ends move).
fn some_tie_lines(pd: &TernaryPhaseDiagram, count: usize) -> Vec<([f64; 2], [f64; 2])> {
    let mut out = Vec::new();
    for f in &pd.families {
        let tls = &f.tie_lines;
        if tls.is_empty() {
            continue;
        }
        let d = |a: &Composition, b: &Composition| (a.p - b.p).hypot(a.n - b.n);
        let mut along = vec![0.0];
        for w in tls.windows(2) {
            let step = d(&w[0].alpha, &w[1].alpha) + d(&w[0].beta, &w[1].beta);
            along.push(along.last().unwrap() + step);
        }
        let total = *along.last().unwrap();
        let mut next = 0.0;
        for (tl, &s) in tls.iter().zip(&along) {
            if s >= next {
                out.push((tl.alpha.pn(), tl.beta.pn()));
                next += total / count as f64;
            }
        }
    }
    out
}

/// The binodal as curves: the α ends and the β ends of each family, joined through a critical
/// end.
fn binodal_curves(pd: &TernaryPhaseDiagram) -> Vec<Vec<[f64; 2]>> {
    let mut out = Vec::new();
    for f in &pd.families {
        let a: Vec<[f64; 2]> = f.tie_lines.iter().map(|t| t.alpha.pn()).collect();
        let b: Vec<[f64; 2]> = f.tie_lines.iter().map(|t| t.beta.pn()).collect();
        match f.ends {
            [_, FamilyEnd::Critical(c)] => {
                let mut curve = a;
                curve.push(c);
                curve.extend(b.into_iter().rev());
                out.push(curve);
            }
            [FamilyEnd::Critical(c), _] => {
                let mut curve: Vec<[f64; 2]> = a.into_iter().rev().collect();
                curve.push(c);
                curve.extend(b);
                out.push(curve);
            }
            _ => {
                out.push(a);
                out.push(b);
            }
        }
    }
    out
}

/// Compute the diagram of the scene's model and write the three files into `out`. Every check
/// comes first: a bad scene or initial file writes nothing.
pub fn phase_diagram(cfg: &SceneConfig, out: &Path) -> Result<Vec<PathBuf>> {
    let model = ternary_model(cfg, "`sphch phase-diagram`")?;
    let marks = initial_compositions(cfg)?;
    let pd = TernaryPhaseDiagram::of(&model.free_energy);
    let (binodal, spinodal) = (binodal_csv(&pd), spinodal_csv(&pd));
    std::fs::create_dir_all(out).map_err(|e| crate::error::Error::io(out, e))?;
    let paths: Vec<PathBuf> = FILES.iter().map(|f| out.join(f)).collect();
    write_atomic(&paths[0], binodal.as_bytes())?;
    write_atomic(&paths[1], spinodal.as_bytes())?;
    diagram_png(&paths[2], cfg, &pd, &marks, &[], ["", "", ""])?;
    Ok(paths)
}

/// The triangle of `cfg`'s model (`pd`) with the scene's initial compositions `marks` and a
/// composition path (`path_labels`: its legend entry, first and last point), to `png`.
pub(crate) fn diagram_png(
    png: &Path,
    cfg: &SceneConfig,
    pd: &TernaryPhaseDiagram,
    marks: &[(String, [f64; 2])],
    path: &[[f64; 2]],
    path_labels: [&str; 3],
) -> Result<()> {
    let model = ternary_model(cfg, "the ternary diagram")?;
    let fe = &model.free_energy;
    let title = format!(
        "{}: N = {}, {}, {}; χ_PS = {}, χ_PN = {}, χ_SN = {}",
        cfg.name, fe.n_p, fe.n_s, fe.n_n, fe.chi_ps, fe.chi_pn, fe.chi_sn
    );
    crate::plot::ternary_png(
        png,
        &crate::plot::TernaryFigure {
            title: &title,
            binodal: &binodal_curves(pd),
            spinodal: &pd.spinodal,
            tie_lines: &some_tie_lines(pd, 14),
            three_phase: &pd
                .families
                .iter()
                .flat_map(|f| {
                    [
                        (f.ends[0], f.tie_lines.first()),
                        (f.ends[1], f.tie_lines.last()),
                    ]
                })
                .filter_map(|(e, t)| match (e, t) {
                    (FamilyEnd::ThreePhase, Some(t)) => Some((t.alpha.pn(), t.beta.pn())),
                    _ => None,
                })
                .collect::<Vec<_>>(),
            critical: &pd.critical_points(),
            marks: &marks
                .iter()
                .map(|(label, phi)| (*phi, label.clone()))
                .collect::<Vec<_>>(),
            path,
            path_labels,
        },
    )
    .map_err(crate::error::Error::Output)
}
