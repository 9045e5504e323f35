//! `sphch analyze RUN_DIR` on a ternary run: the membrane a NIPS film has made, snapshot by
//! snapshot ([`crate::analysis::membrane`] defines every measure).
//!
//! It takes a 2D run with a layered start (`initial.kind = "layers"`: the film is band 0, the
//! bath band 1) and a free-surface last axis, and writes, only once every snapshot has been
//! measured:
//!
//! * `membrane.csv`: `t,top_y,film_thickness,skin_thickness,sublayer_porosity,pore_count,
//!   pore_mean_area,pore_diameter,percolates,sublayer_percolates,phi_p_rich`, one row per snapshot in t order;
//! * `porosity.csv`: `t,depth,porosity`, the polymer-lean fraction of each film row against its
//!   depth below the top surface, long format (the film's thickness changes with t).
//!
//! The polymer-rich threshold `phi_p_rich` is the midpoint in φ_P of the tie-line through the
//! film's initial composition; a film that starts in its one-phase region (as in NIPS, where the
//! non-solvent drives it into the two-phase region) has none, and the tie-line through the box's
//! mean composition — the whole system's equilibrium, bath against membrane matrix — is used.

use crate::analysis::membrane::{measure, Grid, Levels, Membrane};
use crate::bad_input;
use crate::commands::phase_diagram::initial_compositions;
use crate::config::{InitialConfig, SceneConfig};
use crate::error::Result;
use crate::io::{write_atomic, RunDir};
use crate::model::ternary_phase_diagram::tie_line_through;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The files written.
pub const FILES: [&str; 2] = ["membrane.csv", "porosity.csv"];

/// The header of `membrane.csv`.
pub const MEMBRANE_COLUMNS: &str = "t,top_y,film_thickness,skin_thickness,sublayer_porosity,pore_count,pore_mean_area,pore_diameter,percolates,sublayer_percolates,phi_p_rich";

/// What the membrane analysis found.
#[derive(Clone, Debug)]
pub struct MembraneAnalysis {
    pub levels: Levels,
    /// Which tie-line gave the threshold.
    pub threshold_from: String,
    pub grid: Grid,
    /// `(t, membrane)` in t order.
    pub snapshots: Vec<(f64, Membrane)>,
    pub files: Vec<PathBuf>,
}

/// The film and the bath of a NIPS scene, or the refusal that says what is analysed.
fn film_and_bath(run: &RunDir) -> Result<([f64; 2], [f64; 2])> {
    let cfg = run.config();
    let needs = "`sphch analyze` on a ternary run measures the membrane of a film under a bath (NIPS): it needs a 2D run with `initial.kind = \"layers\"` (band 0 the film on the bottom wall, band 1 the bath above it) and a free-surface last axis (`domain.boundary = [..., \"free_surface\"]`)";
    let layers = match &cfg.initial {
        InitialConfig::TernaryLayers(l) if l.layers.len() >= 2 => l,
        InitialConfig::TernaryLayers(_) => {
            return Err(bad_input!(
                "{}: {needs}; this run's `initial.layers` has one band, no bath",
                run.config_path().display()
            ))
        }
        other => {
            let kind = match other {
                InitialConfig::TernaryUniformNoise(_) => "uniform_noise",
                InitialConfig::File(_) => "file",
                _ => "a binary start",
            };
            return Err(bad_input!(
                "{}: {needs}; this run starts from `initial.kind = \"{kind}\"`",
                run.config_path().display()
            ));
        }
    };
    let lattice = run.lattice_2d("`sphch analyze` on a ternary run")?;
    if lattice.periodic[1] {
        return Err(bad_input!(
            "{}: {needs}; this run's last axis is periodic, so its bands are stripes, not a film",
            run.config_path().display()
        ));
    }
    Ok((layers.layers[0].phi, layers.layers[1].phi))
}

/// The polymer-rich threshold and where it came from (see the module's doc).
pub(crate) fn rich_threshold(cfg: &SceneConfig, film: [f64; 2]) -> Result<(f64, String)> {
    let model = crate::commands::phase_diagram::ternary_model(cfg, "`sphch analyze`")?;
    let fe = &model.free_energy;
    let mid = |tl: crate::model::TieLine| 0.5 * (tl.alpha.p + tl.beta.p);
    if let Ok(tl) = tie_line_through(fe, film) {
        return Ok((
            mid(tl),
            format!(
                "the tie-line through the film's initial composition ({}, {})",
                film[0], film[1]
            ),
        ));
    }
    let mean = initial_compositions(cfg)?
        .pop()
        .map(|m| m.1)
        .unwrap_or(film);
    match tie_line_through(fe, mean) {
        Ok(tl) => Ok((
            mid(tl),
            format!(
                "the tie-line through the box's mean composition ({:.6}, {:.6}); the film's initial composition ({}, {}) is one phase",
                mean[0], mean[1], film[0], film[1]
            ),
        )),
        Err(why) => Err(bad_input!(
            "no tie-line passes through the film's initial composition ({}, {}) or the box's mean composition ({:.6}, {:.6}) ({why:?}): the system has no two phases, so there is no polymer-rich and polymer-lean phase to measure a membrane by",
            film[0], film[1], mean[0], mean[1]
        )),
    }
}

/// An optional number for the CSV: empty when not finite.
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        String::new()
    }
}

/// `membrane.csv`'s text.
pub fn membrane_csv(rows: &[(f64, Membrane)], grid: &Grid, rich: f64) -> String {
    let mut s = format!("{MEMBRANE_COLUMNS}\n");
    for (t, m) in rows {
        let film = m.top_row.is_some();
        let _ = writeln!(
            s,
            "{t:?},{},{:?},{:?},{},{},{},{},{},{},{rich:?}",
            num(m.top_y(grid)),
            m.film_thickness(grid),
            m.skin_thickness(grid),
            num(m.sublayer_porosity),
            if film {
                m.pores.count.to_string()
            } else {
                String::new()
            },
            num(m.pores.mean_area),
            num(m.pores.diameter),
            u8::from(m.percolates),
            u8::from(m.sublayer_percolates),
        );
    }
    s
}

/// `porosity.csv`'s text (long format).
pub fn porosity_csv(rows: &[(f64, Membrane)], grid: &Grid) -> String {
    let mut s = String::from("t,depth,porosity\n");
    for (t, m) in rows {
        for (d, p) in m.porosity.iter().enumerate() {
            let _ = writeln!(s, "{t:?},{:?},{p:?}", d as f64 * grid.spacing);
        }
    }
    s
}

/// Measure every snapshot of the ternary run in `dir` and write [`FILES`] into it.
pub fn analyze_membrane(dir: &Path) -> Result<MembraneAnalysis> {
    let run = RunDir::open(dir)?;
    let (film, bath) = film_and_bath(&run)?;
    let lattice = run.lattice_2d("`sphch analyze` on a ternary run")?;
    let grid = Grid {
        nx: lattice.nx,
        ny: lattice.ny,
        spacing: lattice.spacing,
        periodic_x: lattice.periodic[0],
    };
    let (rich_above, threshold_from) = rich_threshold(run.config(), film)?;
    let levels = Levels {
        rich_above,
        surface_level: 0.5 * (film[0] + bath[0]),
    };
    let entries = run.entries()?;
    if entries.is_empty() {
        return Err(bad_input!(
            "{}: lists no snapshots",
            run.pvd_path().display()
        ));
    }
    let mut snapshots = Vec::with_capacity(entries.len());
    for k in 0..entries.len() {
        let s = run.snapshot(k)?;
        snapshots.push((s.t, measure(s.field("phi_p")?, &grid, &levels)));
    }
    snapshots.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Everything is measured; now write.
    let files: Vec<PathBuf> = FILES.iter().map(|f| dir.join(f)).collect();
    write_atomic(
        &files[0],
        membrane_csv(&snapshots, &grid, rich_above).as_bytes(),
    )?;
    write_atomic(&files[1], porosity_csv(&snapshots, &grid).as_bytes())?;
    Ok(MembraneAnalysis {
        levels,
        threshold_from,
        grid,
        snapshots,
        files,
    })
}

/// What `analyze` prints: the threshold, its source, and the last snapshot's measures.
pub fn summary(a: &MembraneAnalysis) -> String {
    let mut s = format!(
        "polymer-rich: phi_p > {:.6}, the midpoint of {}; top surface: the highest row with mean phi_p >= {:.6}\n",
        a.levels.rich_above, a.threshold_from, a.levels.surface_level
    );
    if let Some((t, m)) = a.snapshots.last() {
        let g = &a.grid;
        let _ = writeln!(
            s,
            "t = {t}: film {} thick, skin {}, sublayer porosity {:.3}, {} pores of mean area {:.3} (diameter {:.3}), {}, {}",
            m.film_thickness(g),
            m.skin_thickness(g),
            m.sublayer_porosity,
            m.pores.count,
            m.pores.mean_area,
            m.pores.diameter,
            if m.percolates { "pores percolate top to bottom" } else { "pores do not percolate" },
            if m.sublayer_percolates { "the sublayer is open from under the skin to the wall" } else { "the sublayer is closed" }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::membrane::Pores;

    #[test]
    fn undefined_measures_are_empty_fields() {
        let grid = Grid {
            nx: 4,
            ny: 8,
            spacing: 0.5,
            periodic_x: true,
        };
        let none = Membrane {
            top_row: None,
            skin_rows: 0,
            skin_top_row: None,
            porosity: Vec::new(),
            sublayer_porosity: f64::NAN,
            pores: Pores {
                count: 0,
                mean_area: f64::NAN,
                diameter: f64::NAN,
            },
            percolates: false,
            sublayer_percolates: false,
        };
        let film = Membrane {
            top_row: Some(2),
            skin_rows: 1,
            skin_top_row: Some(2),
            porosity: vec![0.0, 0.25, 0.5],
            sublayer_porosity: 0.375,
            pores: Pores {
                count: 1,
                mean_area: 0.75,
                diameter: 1.0,
            },
            percolates: true,
            sublayer_percolates: true,
        };
        let rows = [(0.0, film), (5.0, none)];
        let csv = membrane_csv(&rows, &grid, 0.3);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], MEMBRANE_COLUMNS);
        assert_eq!(lines[1], "0.0,1.25,1.5,0.5,0.375,1,0.75,1.0,1,1,0.3");
        assert_eq!(lines[2], "5.0,,0.0,0.0,,,,,0,0,0.3");
        assert_eq!(
            porosity_csv(&rows, &grid),
            "t,depth,porosity\n0.0,0.0,0.0\n0.0,0.5,0.25\n0.0,1.0,0.5\n"
        );
    }
}
