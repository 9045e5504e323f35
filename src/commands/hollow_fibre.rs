//! `sphch analyze RUN_DIR` on a hollow fibre: a ternary run whose start is concentric regions
//! (`initial.kind = "rings"`), a dope ring between a bore and a bath. Measured on each snapshot's
//! image (the particles interpolated onto the box's grid, nodes with `inside` = 1), in rings of
//! nodes one spacing wide about the box's centre:
//!
//! * the **wall** is the rings whose mean φ_P reaches the surface level (midway between the
//!   dope's and the bath's initial φ_P); its **bore face** is the innermost, its **bath face** the
//!   outermost;
//! * a **skin** is the first run of rings, scanning inwards from the bath face or outwards from
//!   the bore face, whose polymer-rich fraction is ≥ 0.9, beginning within 3 rings of the face
//!   (the rules of a flat film's skin, [`crate::analysis::membrane::skin`]); a bore skin that
//!   reaches to within 3 rings of the bath face is both faces' skin (a dense wall);
//! * the **wall porosity** is the polymer-lean fraction of the wall's nodes between the skins.
//!
//! Polymer-rich is φ_P above the midpoint of the tie-line a flat film's analysis uses. Writes
//! `fibre.csv` (`t,bore_face_r,bath_face_r,bore_skin,bath_skin,wall_porosity,phi_p_rich`) and
//! `radial.csv` (`t,r,phi_p,porosity`, long format), only once every snapshot is measured.

use crate::analysis::membrane::{skin, SURFACE_EDGE_ROWS};
use crate::bad_input;
use crate::commands::membrane::rich_threshold;
use crate::config::InitialConfig;
use crate::error::Result;
use crate::io::{write_atomic, RunDir};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub const FILES: [&str; 2] = ["fibre.csv", "radial.csv"];

/// One snapshot's fibre.
#[derive(Clone, Debug, PartialEq)]
pub struct Fibre {
    /// Radii (ring centres) of the wall's faces; NaN when no ring reaches the surface level.
    pub bore_face: f64,
    pub bath_face: f64,
    /// Skin thicknesses (rings · spacing), 0 where none.
    pub bore_skin: f64,
    pub bath_skin: f64,
    pub wall_porosity: f64,
    /// `(r, mean φ_P, polymer-lean fraction)` of every ring holding an inside node.
    pub profile: Vec<(f64, f64, f64)>,
}

#[derive(Clone, Debug)]
pub struct FibreAnalysis {
    pub rich_above: f64,
    pub surface_level: f64,
    pub threshold_from: String,
    pub snapshots: Vec<(f64, Fibre)>,
    pub files: Vec<PathBuf>,
}

/// Whether `analyze` takes a run as a hollow fibre.
pub fn is_fibre(run: &RunDir) -> bool {
    matches!(&run.config().initial, InitialConfig::TernaryRings(g) if g.rings.len() >= 2)
}

/// Measure a snapshot's image: `phi_p` and `inside` on `counts` nodes `spacing` apart, rings
/// about `centre`.
pub fn measure(
    phi_p: &[f64],
    inside: &[f64],
    counts: [usize; 2],
    spacing: f64,
    centre: [f64; 2],
    rich_above: f64,
    surface_level: f64,
) -> Fibre {
    let mut rings: Vec<(f64, usize, usize)> = Vec::new(); // Σ φ_P, nodes, lean nodes
    for iy in 0..counts[1] {
        for ix in 0..counts[0] {
            let k = ix + counts[0] * iy;
            if inside[k] < 0.5 {
                continue;
            }
            let (x, y) = ((ix as f64 + 0.5) * spacing, (iy as f64 + 0.5) * spacing);
            let r = ((x - centre[0]).powi(2) + (y - centre[1]).powi(2)).sqrt();
            let b = (r / spacing) as usize;
            if rings.len() <= b {
                rings.resize(b + 1, (0.0, 0, 0));
            }
            rings[b].0 += phi_p[k];
            rings[b].1 += 1;
            rings[b].2 += usize::from(!(phi_p[k] > rich_above));
        }
    }
    let profile: Vec<(f64, f64, f64)> = rings
        .iter()
        .enumerate()
        .filter(|r| r.1 .1 > 0)
        .map(|(b, &(sum, n, lean))| {
            let r = (b as f64 + 0.5) * spacing;
            (r, sum / n as f64, lean as f64 / n as f64)
        })
        .collect();
    let wall: Vec<usize> = (0..profile.len())
        .filter(|&k| profile[k].1 >= surface_level)
        .collect();
    let (Some(&first), Some(&last)) = (wall.first(), wall.last()) else {
        return Fibre {
            bore_face: f64::NAN,
            bath_face: f64::NAN,
            bore_skin: 0.0,
            bath_skin: 0.0,
            wall_porosity: f64::NAN,
            profile,
        };
    };
    let porosity: Vec<f64> = profile[first..=last].iter().map(|p| p.2).collect();
    let (bore_lead, bore_rows) = skin(&porosity).unwrap_or((0, 0));
    let outward = bore_lead + bore_rows;
    // A bore skin that reaches to within the bath face's lead-in is the bath face's skin too:
    // the wall is one dense run. Otherwise the bath face's skin lies in the rings it leaves.
    let (bath_rows, inward) = if bore_rows > 0 && porosity.len() - outward < SURFACE_EDGE_ROWS {
        (bore_rows, porosity.len() - bore_lead)
    } else {
        let inward_profile: Vec<f64> = porosity[outward..].iter().rev().copied().collect();
        let (lead, rows) = skin(&inward_profile).unwrap_or((0, 0));
        (rows, lead + rows)
    };
    // Between the skins (each counted from its face, its lead-in rings included).
    let (lo, hi) = (first + outward, (last + 1).saturating_sub(inward));
    let between = if lo < hi { &profile[lo..hi] } else { &[][..] };
    let (nodes, lean) = between.iter().fold((0.0, 0.0), |(n, l), p| {
        let count = rings[(p.0 / spacing) as usize].1 as f64;
        (n + count, l + p.2 * count)
    });
    Fibre {
        bore_face: profile[first].0,
        bath_face: profile[last].0,
        bore_skin: bore_rows as f64 * spacing,
        bath_skin: bath_rows as f64 * spacing,
        wall_porosity: if nodes > 0.0 { lean / nodes } else { f64::NAN },
        profile,
    }
}

/// Measure every snapshot of the hollow-fibre run in `dir` and write [`FILES`] into it.
pub fn analyze_fibre(dir: &Path) -> Result<FibreAnalysis> {
    let run = RunDir::open(dir)?;
    let cfg = run.config().clone();
    let InitialConfig::TernaryRings(g) = &cfg.initial else {
        return Err(bad_input!(
            "{}: a hollow fibre starts from `initial.kind = \"rings\"`",
            run.config_path().display()
        ));
    };
    let dope = g
        .rings
        .iter()
        .map(|r| r.phi)
        .max_by(|a, b| a[0].total_cmp(&b[0]))
        .expect("validated: rings are not empty");
    let bath = g.rings[g.rings.len() - 1].phi;
    let (rich_above, threshold_from) = rich_threshold(&cfg, dope)?;
    let surface_level = 0.5 * (dope[0] + bath[0]);
    let d = &cfg.domain;
    let counts = [d.particles[0], d.particles[1]];
    let c = d.centre();
    let entries = run.entries()?.len();
    let mut snapshots = Vec::with_capacity(entries);
    for k in 0..entries {
        let s = run.snapshot(k)?;
        let fibre = measure(
            s.field("phi_p")?,
            s.field("inside")?,
            counts,
            d.spacing,
            [c[0], c[1]],
            rich_above,
            surface_level,
        );
        snapshots.push((s.t, fibre));
    }
    snapshots.sort_by(|a, b| a.0.total_cmp(&b.0));
    let num = |v: f64| {
        if v.is_finite() {
            format!("{v:?}")
        } else {
            String::new()
        }
    };
    let mut fibre =
        String::from("t,bore_face_r,bath_face_r,bore_skin,bath_skin,wall_porosity,phi_p_rich\n");
    let mut radial = String::from("t,r,phi_p,porosity\n");
    for (t, f) in &snapshots {
        let _ = writeln!(
            fibre,
            "{t:?},{},{},{:?},{:?},{},{rich_above:?}",
            num(f.bore_face),
            num(f.bath_face),
            f.bore_skin,
            f.bath_skin,
            num(f.wall_porosity)
        );
        for (r, p, lean) in &f.profile {
            let _ = writeln!(radial, "{t:?},{r:?},{p:?},{lean:?}");
        }
    }
    let files: Vec<PathBuf> = FILES.iter().map(|f| dir.join(f)).collect();
    write_atomic(&files[0], fibre.as_bytes())?;
    write_atomic(&files[1], radial.as_bytes())?;
    Ok(FibreAnalysis {
        rich_above,
        surface_level,
        threshold_from,
        snapshots,
        files,
    })
}

/// What `analyze` prints.
pub fn summary(a: &FibreAnalysis) -> String {
    let mut s = format!(
        "polymer-rich: phi_p > {:.6}, the midpoint of {}; the wall: rings with mean phi_p >= {:.6}\n",
        a.rich_above, a.threshold_from, a.surface_level
    );
    if let Some((t, f)) = a.snapshots.last() {
        let porosity = if f.wall_porosity.is_finite() {
            format!("wall porosity {:.3} between the skins", f.wall_porosity)
        } else {
            "no rings between the skins: a dense wall".to_string()
        };
        let _ = writeln!(
            s,
            "t = {t}: wall from r = {:.1} to {:.1}, bore skin {}, bath skin {}, {porosity}",
            f.bore_face, f.bath_face, f.bore_skin, f.bath_skin
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall from r = 10 to 30 with a dense skin 2 rings thick on the bore face, 4 on the bath
    /// face, and a sublayer lean at every other node between them; then the same wall all dense.
    #[test]
    fn skins_and_wall_porosity_of_a_drawn_fibre() {
        let n = 80;
        let (mut phi, inside) = (vec![0.005; n * n], vec![1.0; n * n]);
        for iy in 0..n {
            for ix in 0..n {
                let (x, y) = (ix as f64 + 0.5 - 40.0, iy as f64 + 0.5 - 40.0);
                let b = (x * x + y * y).sqrt() as usize;
                phi[ix + n * iy] = match b {
                    10..=11 | 26..=29 => 0.4,
                    12..=25 => {
                        if (ix + iy) % 2 == 0 {
                            0.4
                        } else {
                            0.05
                        }
                    }
                    _ => 0.005,
                };
            }
        }
        let f = measure(&phi, &inside, [n, n], 1.0, [40.0, 40.0], 0.2, 0.1);
        assert_eq!((f.bore_face, f.bath_face), (10.5, 29.5));
        assert_eq!((f.bore_skin, f.bath_skin), (2.0, 4.0));
        assert!((f.wall_porosity - 0.5).abs() < 0.02, "{}", f.wall_porosity);
        let dense: Vec<f64> = phi
            .iter()
            .map(|&p| if p > 0.01 { 0.4 } else { p })
            .collect();
        let f = measure(&dense, &inside, [n, n], 1.0, [40.0, 40.0], 0.2, 0.1);
        assert_eq!((f.bore_skin, f.bath_skin), (20.0, 20.0));
        assert!(f.wall_porosity.is_nan());
    }
}
