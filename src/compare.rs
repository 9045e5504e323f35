//! `sphch compare RUN REFERENCE`: how far one run's snapshots are from another's at the times both
//! wrote — the check a researcher makes before trusting the adaptive scheme over the paper's
//! explicit step — and what each run cost.

use crate::accuracy::pattern_error;
use crate::error::{Error, Result};
use crate::output::{read_vtu, PvdCollection};
use crate::{bad_input, config};
use std::fmt::Write;
use std::path::Path;

/// One common snapshot time.
#[derive(Clone, Debug)]
pub struct Difference {
    pub t: f64,
    /// ‖c − c_ref‖ / ‖c_ref − ⟨c_ref⟩‖ (RMS over particles).
    pub pattern_error: f64,
    pub max_abs: f64,
}

struct RunData {
    name: String,
    snapshots: Vec<(f64, Vec<f64>)>,
    wall_s: Option<f64>,
}

fn load(dir: &Path) -> Result<RunData> {
    let cfg_path = dir.join("config.toml");
    let text = std::fs::read_to_string(&cfg_path)
        .map_err(|e| bad_input!("{}: not a run directory ({e})", cfg_path.display()))?;
    let cfg = config::parse(&text, &cfg_path.display().to_string(), &[])?;
    let pvd = PvdCollection::load(&dir.join(format!("{}.pvd", cfg.name)))?;
    let mut snapshots = Vec::new();
    for (t, file) in pvd.entries() {
        let (_, fields) = read_vtu(&dir.join(file))?;
        let c = fields
            .into_iter()
            .find(|f| f.0 == "c")
            .ok_or_else(|| Error::Output(format!("{}: no field c", dir.join(file).display())))?
            .1;
        snapshots.push((*t, c));
    }
    // The run's total wall time: the last row's wall_s.
    let wall_s = std::fs::read_to_string(dir.join("timeseries.csv"))
        .ok()
        .and_then(|csv| {
            let mut lines = csv.lines();
            let col = lines.next()?.split(',').position(|h| h == "wall_s")?;
            lines.last()?.split(',').nth(col)?.parse().ok()
        });
    Ok(RunData {
        name: cfg.name,
        snapshots,
        wall_s,
    })
}

/// The differences at every snapshot time the two runs share, and a Markdown report.
pub fn compare(run: &Path, reference: &Path) -> Result<(Vec<Difference>, String)> {
    let a = load(run)?;
    let b = load(reference)?;
    let n = |d: &RunData| d.snapshots.first().map_or(0, |s| s.1.len());
    if n(&a) != n(&b) {
        return Err(bad_input!(
            "{} has {} particles per snapshot, {} has {}: compare runs of the same scene",
            run.display(),
            n(&a),
            reference.display(),
            n(&b)
        ));
    }
    let mut out = Vec::new();
    for (t, c) in &a.snapshots {
        let Some((_, r)) = b
            .snapshots
            .iter()
            .find(|(tr, _)| (tr - t).abs() <= 1e-9 * t.abs().max(1.0))
        else {
            continue;
        };
        let max_abs = c
            .iter()
            .zip(r)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        out.push(Difference {
            t: *t,
            pattern_error: pattern_error(c, r),
            max_abs,
        });
    }
    if out.is_empty() {
        return Err(bad_input!(
            "{} and {} share no snapshot time; give both runs common output.vtk_times",
            run.display(),
            reference.display()
        ));
    }
    let mut report = format!(
        "{} ({}) against {} ({})\n\n| t | pattern error | max |c − c_ref| |\n|---|---|---|\n",
        a.name,
        run.display(),
        b.name,
        reference.display()
    );
    for d in &out {
        let _ = writeln!(
            report,
            "| {} | {:.3e} | {:.3e} |",
            d.t, d.pattern_error, d.max_abs
        );
    }
    if let (Some(wa), Some(wb)) = (a.wall_s, b.wall_s) {
        let _ = writeln!(
            report,
            "\nwall time: {wa:.1} s against {wb:.1} s ({:.1}× faster)",
            wb / wa
        );
    }
    Ok((out, report))
}
