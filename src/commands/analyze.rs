//! `sphch analyze RUN_DIR`: the coarsening law from a binary run's snapshots (the paper's
//! Fig. 2), in 2D or 3D; a ternary run's membrane goes to [`crate::commands::membrane`]
//! ([`analyze_run`]).
//!
//! For every snapshot in `RUN_DIR/<name>.pvd` it measures three sizes of the pattern in c:
//!
//! * `omega_canny`: the interface size Ω by Canny edge detection, as the paper does
//!   ([`crate::analysis::canny`]; σ = 1 spacing, hysteresis thresholds 0.03 / 0.06 in c per
//!   spacing, periodic axes wrapped); 2D only, NaN in 3D;
//! * `omega_contour`: the length of the c = 0.5 iso-line by marching squares
//!   ([`crate::analysis::interface`]) in 2D, the area of the c = 0.5 isosurface by marching
//!   tetrahedra ([`crate::analysis::isosurface`]) in 3D;
//! * `length_sk`: the structure-factor length 2π/⟨k⟩ ([`crate::analysis::structure`]).
//!
//! It fits Ω ∝ t^a (Ω_canny in 2D, the isosurface area in 3D) over the coarsening range
//! ([`crate::analysis::coarsening`]: from the end of the early stage to 2π/⟨k⟩ = ¼ of the
//! box) and writes, all atomically and only once everything has been computed:
//!
//! * `coarsening.csv`: columns `t,omega_canny,omega_contour,length_sk`;
//! * `coarsening.json`: `exponent`, `exponent_ci` (95 %), `t_min`, `t_max`, `method`, and more;
//! * `coarsening.png`: Ω_canny (2D) and Ω_contour against t on log–log axes, the fit and
//!   t^(−1/3);
//! * `coarsening_slope.png`: the effective exponent d ln Ω / d ln t over sliding half-decade
//!   windows against t, with −1/3 (also in the json as `local_exponents`): a straight power law
//!   is a flat line here, so this shows whether, and where, the fitted range is one.

use crate::analysis::canny::{canny_omega, CannyParams};
use crate::analysis::coarsening::{
    fit_coarsening, local_exponents, CoarseningFit, Measures, Omega,
};
use crate::analysis::fit::PowerLawFit;
use crate::analysis::interface::contour_length;
use crate::analysis::isosurface::isosurface_area;
use crate::analysis::percolation::{film_spans, FilmSpan};
use crate::analysis::structure::structure_factor;
use crate::bad_input;
use crate::commands::membrane::{analyze_membrane, MembraneAnalysis};
use crate::config::InitialConfig;
use crate::error::{Error, Result};
use crate::io::{write_atomic, RunDir};
use crate::plot::{lines_png, loglog_png, LogLogSeries, PowerLaw};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Largest admitted structure length, as a fraction of the shorter box side.
pub(crate) const BOX_FRACTION: f64 = 0.25;
/// Width of the sliding windows of the effective exponents, in decades of t.
pub(crate) const LOCAL_WINDOW_DECADES: f64 = 0.5;
/// Iso-level of the contour length.
pub(crate) const CONTOUR_LEVEL: f64 = 0.5;

/// What `analyze` found.
#[derive(Clone, Debug)]
pub struct Analysis {
    pub measures: Vec<Measures>,
    pub fit: CoarseningFit,
    pub params: CannyParams,
    pub box_length: f64,
    pub files: Vec<PathBuf>,
}

/// What `analyze` measured: a binary run's coarsening, a ternary film's membrane.
#[derive(Clone, Debug)]
pub enum Outcome {
    Coarsening(Analysis),
    Membrane(MembraneAnalysis),
    Fibre(crate::commands::hollow_fibre::FibreAnalysis),
}

/// `sphch analyze DIR`: the membrane of a ternary run, the coarsening of a binary one.
pub fn analyze_run(dir: &Path) -> Result<Outcome> {
    let run = RunDir::open(dir)?;
    if crate::commands::hollow_fibre::is_fibre(&run) {
        crate::commands::hollow_fibre::analyze_fibre(dir).map(Outcome::Fibre)
    } else if run.config().model.is_ternary() {
        analyze_membrane(dir).map(Outcome::Membrane)
    } else {
        analyze(dir).map(Outcome::Coarsening)
    }
}

/// A run's measures (sorted by t), which of them is Ω for its dimension (Canny in 2D, the
/// isosurface area in 3D), and, with a free last axis, each snapshot's film percolation.
pub(crate) struct Measured {
    pub run: RunDir,
    pub measures: Vec<Measures>,
    pub omega: Omega,
    /// `(t, film)` in t order, when the last axis is a free surface.
    pub films: Option<Vec<(f64, FilmSpan)>>,
}

/// The mean c at a layered start's film surface: midway between the bottom band's c0 and the
/// top band's (as the ternary membrane's surface level); `None` for any other start, whose film
/// is the whole box.
fn surface_level(run: &RunDir) -> Option<f64> {
    match &run.config().initial {
        InitialConfig::Layers(l) if l.layers.len() >= 2 => {
            Some(0.5 * (l.layers[0].c0 + l.layers[l.layers.len() - 1].c0))
        }
        _ => None,
    }
}

/// Load a run's scene and snapshots and measure each one.
pub(crate) fn measure_run(dir: &Path, params: &CannyParams) -> Result<Measured> {
    let run = RunDir::open(dir)?;
    let counts = run.counts().to_vec();
    let periodic = run.periodic();
    let spacing = run.spacing();
    let film = periodic.last() == Some(&false);
    let surface = surface_level(&run);
    let mut films = Vec::new();
    let omega = match counts.len() {
        2 => Omega::Canny,
        3 => Omega::Contour,
        d => {
            return Err(bad_input!(
                "{}: key `domain.particles` = {counts:?}: analyze needs a 2D or 3D run, this one has {d} axes",
                run.config_path().display()
            ))
        }
    };
    let entries = run.entries()?;
    if entries.is_empty() {
        return Err(bad_input!(
            "{}: lists no snapshots",
            run.pvd_path().display()
        ));
    }
    let mut measures = Vec::with_capacity(entries.len());
    for k in 0..entries.len() {
        let snapshot = run.snapshot(k)?;
        let c = snapshot.field("c")?;
        let sf = structure_factor(c, &counts, spacing);
        let (omega_canny, omega_contour) = if omega == Omega::Canny {
            let (n, p) = ([counts[0], counts[1]], [periodic[0], periodic[1]]);
            (
                canny_omega(c, n[0], n[1], spacing, p, params),
                contour_length(c, n[0], n[1], spacing, p, CONTOUR_LEVEL),
            )
        } else {
            let n = [counts[0], counts[1], counts[2]];
            let p = [periodic[0], periodic[1], periodic[2]];
            (f64::NAN, isosurface_area(c, n, spacing, p, CONTOUR_LEVEL))
        };
        measures.push(Measures {
            t: snapshot.t,
            omega_canny,
            omega_contour,
            length_sk: sf.length_mean,
        });
        if film {
            let span = film_spans(c, &counts, &periodic, CONTOUR_LEVEL, surface);
            films.push((snapshot.t, span));
        }
    }
    measures.sort_by(|a, b| a.t.total_cmp(&b.t));
    films.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(Measured {
        run,
        measures,
        omega,
        films: film.then_some(films),
    })
}

/// Run the whole analysis and write `coarsening.{csv,json,png}` into `dir`.
pub fn analyze(dir: &Path) -> Result<Analysis> {
    let params = CannyParams::default();
    let Measured {
        run,
        measures,
        omega,
        films,
    } = measure_run(dir, &params)?;
    let box_length = run
        .counts()
        .iter()
        .map(|&n| n as f64 * run.spacing())
        .fold(f64::INFINITY, f64::min);
    // A film's connectivity needs no fit: it is written even where the coarsening law cannot be
    // fitted (a layered film whose pattern is wider than a quarter of the box).
    let mut files = Vec::new();
    if let Some(films) = &films {
        let path = dir.join("percolation.csv");
        write_atomic(&path, percolation_csv(films, run.spacing()).as_bytes())?;
        files.push(path);
    }
    let fit = fit_coarsening(&measures, BOX_FRACTION * box_length, omega).map_err(|e| {
        let written = if films.is_some() {
            " (percolation.csv is written)"
        } else {
            ""
        };
        bad_input!("{}: {e}{written}", run.pvd_path().display())
    })?;

    // Everything is computed; now write.
    let csv_path = dir.join("coarsening.csv");
    let mut csv = String::from("t,omega_canny,omega_contour,length_sk\n");
    for m in &measures {
        let _ = writeln!(
            csv,
            "{:?},{:?},{:?},{:?}",
            m.t, m.omega_canny, m.omega_contour, m.length_sk
        );
    }
    write_atomic(&csv_path, csv.as_bytes())?;
    let json_path = dir.join("coarsening.json");
    let local = local_exponents(&measures, fit.first, LOCAL_WINDOW_DECADES, |x| omega.of(x));
    let local_contour = local_exponents(&measures, fit.first, LOCAL_WINDOW_DECADES, |x| {
        x.omega_contour
    });
    let report = Report::new(&run, &params, &fit, box_length, measures.len(), &local);
    write_atomic(&json_path, report.to_json().as_bytes())?;
    let png_path = dir.join("coarsening.png");
    figure(&png_path, run.name(), &measures, &fit)?;
    let slope_path = dir.join("coarsening_slope.png");
    slope_figure(&slope_path, run.name(), &local, &local_contour, &fit)?;
    files.extend([csv_path, json_path, png_path, slope_path]);
    Ok(Analysis {
        measures,
        fit,
        params,
        box_length,
        files,
    })
}

/// `percolation.csv`: `t,film_top,rich_spans,lean_spans`, one row per snapshot; `film_top` is
/// the coordinate along the last axis of the film's top layer (empty without a film), the others
/// 1 when the phase c ≥ 0.5 (rich) or c < 0.5 (lean) joins the film's two faces, else 0.
fn percolation_csv(films: &[(f64, FilmSpan)], spacing: f64) -> String {
    let mut csv = String::from("t,film_top,rich_spans,lean_spans\n");
    for (t, f) in films {
        let top = f.top.map_or(String::new(), |k| {
            format!("{:?}", (k as f64 + 0.5) * spacing)
        });
        let _ = writeln!(
            csv,
            "{t:?},{top},{},{}",
            u8::from(f.spans[0]),
            u8::from(f.spans[1])
        );
    }
    csv
}

/// How Ω was measured and the range chosen, for the json's `method`.
pub(crate) fn method_text(params: &CannyParams, omega: Omega) -> String {
    if omega == Omega::Contour {
        return "Area of the c = 0.5 isosurface of the lattice image of c by marching tetrahedra \
                (six Kuhn tetrahedra per lattice cell, c linear in each), periodic axes wrapped; \
                Omega = total area in the box. Least-squares fit of ln Omega = a ln t + b over \
                the range rule, 95% interval from Student t with n-2 degrees of freedom."
            .to_string();
    }
    format!(
        "Canny edge detection on the lattice image of c: Gaussian smoothing sigma = {} spacing, \
         central-difference gradient, non-maximum suppression along the gradient at unit distance \
         (cubic interpolation), hysteresis thresholds low = {} and high = {} in c per spacing \
         (absolute, set against the equilibrium interface, peak gradient ~0.25), 8-connected, \
         periodic axes wrapped; Omega = edge pixels x spacing. Least-squares fit of ln Omega = a ln t + b \
         over the range rule, 95% interval from Student t with n-2 degrees of freedom.",
        params.sigma, params.low, params.high
    )
}

/// The range rule, for the json's `range_rule`.
pub(crate) fn range_rule_text(omega: Omega) -> String {
    let name = match omega {
        Omega::Canny => "Omega_canny",
        Omega::Contour => "Omega_contour",
    };
    format!(
        "t > 0; end t_max = last snapshot with 2pi/<k> <= {BOX_FRACTION} x shorter box side \
         (finite-size saturation); start t_min = first snapshot after which {name} decreases \
         at every snapshot up to t_max (end of the early spinodal stage)"
    )
}

/// A fitted power law in the json (`contour_fit`, `length_sk_fit`).
#[derive(Serialize)]
struct FitJson {
    exponent: f64,
    ci95: [f64; 2],
    stderr: f64,
    r2: f64,
}

impl FitJson {
    fn new(f: &PowerLawFit) -> Self {
        FitJson {
            exponent: f.exponent,
            ci95: [f.ci95.0, f.ci95.1],
            stderr: f.stderr,
            r2: f.r2,
        }
    }
}

#[derive(Serialize)]
struct CannyJson {
    sigma: f64,
    low: f64,
    high: f64,
}

#[derive(Serialize)]
struct RunJson {
    name: String,
    particles: Vec<usize>,
    support_radius: f64,
}

#[derive(Serialize)]
struct LocalJson {
    window_decades: f64,
    /// `[t, exponent]` pairs.
    t_and_exponent: Vec<[f64; 2]>,
}

/// `coarsening.json`. Keys are documented in docs/analysis.md; serde_json writes a non-finite number
/// as `null`.
#[derive(Serialize)]
struct Report {
    exponent: f64,
    exponent_ci: [f64; 2],
    exponent_stderr: f64,
    r2: f64,
    reference_exponent: f64,
    t_min: f64,
    t_max: f64,
    decades: f64,
    n_points: usize,
    snapshots: usize,
    /// What Ω is: `"canny"` (2D) or `"isosurface_area"` (3D).
    omega: &'static str,
    method: String,
    range_rule: String,
    /// The Canny parameters; null in 3D, where Ω is the isosurface area.
    canny: Option<CannyJson>,
    box_length: f64,
    length_limit: f64,
    contour_fit: Option<FitJson>,
    length_sk_fit: Option<FitJson>,
    run: RunJson,
    local_exponents: LocalJson,
    warnings: Vec<String>,
}

impl Report {
    fn new(
        run: &RunDir,
        params: &CannyParams,
        fit: &CoarseningFit,
        box_length: f64,
        snapshots: usize,
        local: &[(f64, f64)],
    ) -> Report {
        let c = &fit.omega;
        let mut warnings = Vec::new();
        if fit.decades < 1.0 {
            warnings.push(format!(
                "the coarsening range spans {:.2} decades, less than one",
                fit.decades
            ));
        }
        Report {
            exponent: c.exponent,
            exponent_ci: [c.ci95.0, c.ci95.1],
            exponent_stderr: c.stderr,
            r2: c.r2,
            reference_exponent: -1.0 / 3.0,
            t_min: fit.t_min,
            t_max: fit.t_max,
            decades: fit.decades,
            n_points: c.n,
            snapshots,
            omega: match fit.omega_measure {
                Omega::Canny => "canny",
                Omega::Contour => "isosurface_area",
            },
            method: method_text(params, fit.omega_measure),
            range_rule: range_rule_text(fit.omega_measure),
            canny: (fit.omega_measure == Omega::Canny).then_some(CannyJson {
                sigma: params.sigma,
                low: params.low,
                high: params.high,
            }),
            box_length,
            length_limit: BOX_FRACTION * box_length,
            contour_fit: fit.contour.as_ref().map(FitJson::new),
            length_sk_fit: fit.length_sk.as_ref().map(FitJson::new),
            run: RunJson {
                name: run.name().to_string(),
                particles: run.counts().to_vec(),
                support_radius: run.config().kernel.support_in_spacings(),
            },
            local_exponents: LocalJson {
                window_decades: LOCAL_WINDOW_DECADES,
                t_and_exponent: local.iter().map(|&(t, a)| [t, a]).collect(),
            },
            warnings,
        }
    }

    fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("plain data serialises");
        s.push('\n');
        s
    }
}

/// The contour measure's legend: the iso-line in 2D, the isosurface in 3D.
fn contour_label(fit: &CoarseningFit) -> &'static str {
    match fit.omega_measure {
        Omega::Canny => "Ω contour c = 0.5",
        Omega::Contour => "Ω isosurface area c = 0.5",
    }
}

fn figure(path: &Path, name: &str, m: &[Measures], fit: &CoarseningFit) -> Result<()> {
    let canny: Vec<(f64, f64)> = m.iter().map(|x| (x.t, x.omega_canny)).collect();
    let contour: Vec<(f64, f64)> = m.iter().map(|x| (x.t, x.omega_contour)).collect();
    // The fitted line over the fit range only (> 25 samples so it is drawn without markers).
    let k = 40;
    let line: Vec<(f64, f64)> = (0..=k)
        .map(|i| {
            let t = fit.t_min * (fit.t_max / fit.t_min).powf(i as f64 / k as f64);
            (t, fit.omega.eval(t))
        })
        .collect();
    let c = &fit.omega;
    let label = format!(
        "fit t^a, a = {:.3} [{:.3}, {:.3}], t = {} .. {}",
        c.exponent, c.ci95.0, c.ci95.1, fit.t_min, fit.t_max
    );
    let mid = (fit.t_min * fit.t_max).sqrt();
    let mut series = Vec::with_capacity(3);
    if fit.omega_measure == Omega::Canny {
        series.push(LogLogSeries {
            label: "Ω Canny",
            points: &canny,
            line: false,
        });
    }
    series.push(LogLogSeries {
        label: contour_label(fit),
        points: &contour,
        line: false,
    });
    series.push(LogLogSeries {
        label: &label,
        points: &line,
        line: true,
    });
    let y_label = match fit.omega_measure {
        Omega::Canny => "Ω (interface length)",
        Omega::Contour => "Ω (interface area)",
    };
    loglog_png(
        path,
        &format!("{name}: interface size against time"),
        "t",
        y_label,
        &series,
        &[PowerLaw {
            label: "t^(-1/3)",
            slope: -1.0 / 3.0,
            through: (mid, 1.15 * fit.omega.eval(mid)),
            span: None,
        }],
    )
    .map_err(Error::Output)
}

fn slope_figure(
    path: &Path,
    name: &str,
    omega: &[(f64, f64)],
    contour: &[(f64, f64)],
    fit: &CoarseningFit,
) -> Result<()> {
    let log =
        |v: &[(f64, f64)]| -> Vec<(f64, f64)> { v.iter().map(|p| (p.0.log10(), p.1)).collect() };
    let (a, b) = (fit.t_min.log10(), fit.t_max.log10());
    let reference = vec![(a, -1.0 / 3.0), (b, -1.0 / 3.0)];
    let fitted = vec![(a, fit.omega.exponent), (b, fit.omega.exponent)];
    let fit_label = format!("fit over t = {} .. {}", fit.t_min, fit.t_max);
    let (omega, contour) = (log(omega), log(contour));
    let mut series = Vec::with_capacity(4);
    // In 3D Ω is the contour measure: one curve, not the same one twice.
    if fit.omega_measure == Omega::Canny {
        series.push(LogLogSeries {
            label: "Ω Canny",
            points: &omega,
            line: true,
        });
    }
    series.push(LogLogSeries {
        label: contour_label(fit),
        points: &contour,
        line: true,
    });
    series.push(LogLogSeries {
        label: &fit_label,
        points: &fitted,
        line: true,
    });
    series.push(LogLogSeries {
        label: "-1/3",
        points: &reference,
        line: true,
    });
    lines_png(
        path,
        &format!("{name}: effective exponent over half-decade windows"),
        "log10 t (window centre)",
        "d ln Ω / d ln t",
        &series,
    )
    .map_err(Error::Output)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_numbers_become_null() {
        let f = FitJson {
            exponent: f64::NAN,
            ci95: [f64::NEG_INFINITY, 0.5],
            stderr: f64::INFINITY,
            r2: -0.0,
        };
        let text = serde_json::to_string(&f).unwrap();
        assert_eq!(
            text,
            r#"{"exponent":null,"ci95":[null,0.5],"stderr":null,"r2":-0.0}"#
        );
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(back["exponent"].is_null());
    }
}
