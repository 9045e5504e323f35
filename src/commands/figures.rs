//! `sphch figures DIR`: the pictures users look at, made from what a run or a study wrote.
//! A run directory gives the concentration time series (the paper's Fig. 1 / Fig. 3) and the
//! interface length against t on log–log axes (Fig. 2); a study directory gives error against
//! wall time and, for the fixed-step methods, error against Δt. A ternary run gives a series per
//! component and the film's composition path on the ternary diagram ([`ternary_run_figures`]).
//! A 3D run gives its three mid-plane slices at every snapshot, the isosurface area against t
//! and each snapshot's isosurface as a ParaView surface ([`run_figures_3d`]).

use crate::analysis::isosurface::isosurface_mesh;
use crate::bad_input;
use crate::error::{Error, Result};
use crate::io::rundir::read_study_csv;
use crate::io::{write_atomic, write_vtp, PvdCollection, RunDir, Snapshot};
use crate::plot::{field_series_png, lines_png, loglog_png, LogLogSeries, PowerLaw};
use std::path::{Path, PathBuf};

/// Make every figure `dir` has data for; returns the files written.
pub fn figures(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if dir.join("accuracy.csv").exists() {
        written.extend(accuracy_figure(dir)?);
    }
    if dir.join("config.toml").exists() {
        written.extend(run_figures(dir)?);
    }
    if written.is_empty() {
        return Err(bad_input!(
            "{} holds neither a run (config.toml) nor a study (accuracy.csv)",
            dir.display()
        ));
    }
    Ok(written)
}

fn run_figures(dir: &Path) -> Result<Vec<PathBuf>> {
    let run = RunDir::open(dir)?;
    if run.config().model.is_ternary() {
        return ternary_run_figures(dir, &run);
    }
    if run.counts().len() == 3 {
        return run_figures_3d(dir, &run);
    }
    let lattice = run.lattice_2d("figures")?;
    let (nx, ny) = (lattice.nx, lattice.ny);
    // Read everything before writing anything.
    let (snapshots, times, interface) = read_binary_run(&run)?;
    let fields = labelled_fields(&snapshots)?;

    let panels: Vec<(String, &[f64])> = fields.iter().map(|(_, l, c)| (l.clone(), *c)).collect();
    let series = dir.join("series.png");
    let px = (600 / nx.max(ny)).clamp(1, 4) as u32;
    field_series_png(
        &series,
        &format!("{}: c (dark = 1)", run.name()),
        &panels,
        nx,
        ny,
        px,
        panels.len().clamp(1, 6),
    )
    .map_err(Error::Output)?;

    let mut out = vec![series];
    if !lattice.periodic[1] {
        out.extend(layer_figures(dir, &fields, nx, ny, lattice.spacing, "y")?);
    }
    out.extend(interface_figure(
        dir,
        times,
        interface,
        "Interface length of the c = 0.5 iso-line",
        "interface length",
    )?);
    Ok(out)
}

/// A 3D run: the mid-plane slices of c at every snapshot, one series per plane laid out as the
/// 2D `series.png` (`slices_xy.png` at z = the middle layer, `slices_xz.png`, `slices_yz.png`;
/// the second axis named points up), the isosurface area against t (`interface.png`) and, with
/// a free last axis, the layer-averaged profile along z (`profile.png`, `layers.csv`), and the
/// isosurface of every snapshot with its collection ([`isosurfaces`]).
fn run_figures_3d(dir: &Path, run: &RunDir) -> Result<Vec<PathBuf>> {
    let n = [run.counts()[0], run.counts()[1], run.counts()[2]];
    let periodic = {
        let p = run.periodic();
        [p[0], p[1], p[2]]
    };
    // Read everything before writing anything.
    let (snapshots, times, interface) = read_binary_run(run)?;
    let fields = labelled_fields(&snapshots)?;

    let slices: Vec<[Vec<f64>; 3]> = fields.iter().map(|f| mid_slices(f.2, n)).collect();
    let mut out = Vec::new();
    for (p, (name, w, h, at)) in [
        (
            "xy",
            n[0],
            n[1],
            format!("z = {}", mid_coordinate(n[2], run.spacing())),
        ),
        (
            "xz",
            n[0],
            n[2],
            format!("y = {}", mid_coordinate(n[1], run.spacing())),
        ),
        (
            "yz",
            n[1],
            n[2],
            format!("x = {}", mid_coordinate(n[0], run.spacing())),
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let panels: Vec<(String, &[f64])> = fields
            .iter()
            .zip(&slices)
            .map(|(f, s)| (f.1.clone(), s[p].as_slice()))
            .collect();
        let path = dir.join(format!("slices_{name}.png"));
        let px = (600 / w.max(h)).clamp(1, 4) as u32;
        field_series_png(
            &path,
            &format!("{}: c on the {name} mid-plane {at} (dark = 1)", run.name()),
            &panels,
            w,
            h,
            px,
            panels.len().clamp(1, 6),
        )
        .map_err(Error::Output)?;
        out.push(path);
    }
    if !periodic[2] {
        out.extend(layer_figures(
            dir,
            &fields,
            n[0] * n[1],
            n[2],
            run.spacing(),
            "z",
        )?);
    }
    out.extend(interface_figure(
        dir,
        times,
        interface,
        "Interface area of the c = 0.5 isosurface",
        "interface area",
    )?);
    out.extend(isosurfaces(dir, run, &fields, n, periodic)?);
    Ok(out)
}

/// Each snapshot's isosurface at `output.interface_level` (0.5 in the shipped scenes: the surface
/// whose area is the `interface` column) as VTK PolyData, `<name>-isosurface_<k>.vtp` for the collection's k-th snapshot, and the collection
/// `<name>-isosurface.pvd` listing them at the snapshots' times, so ParaView plays the interface
/// as a surface animation next to the snapshots (a Contour filter needs snapshots with cells).
/// Named by the snapshot's place in the collection, not its file name, so the snapshot format
/// may change. Made on demand here rather than during `run`: a mesh per snapshot costs time and
/// disk a run does not need. Each file is written atomically and the collection last, so it never
/// lists a file that is not complete. Triangles across a periodic seam are drawn just past the
/// box edge ([`isosurface_mesh`]).
fn isosurfaces(
    dir: &Path,
    run: &RunDir,
    fields: &[(f64, String, &[f64])],
    n: [usize; 3],
    periodic: [bool; 3],
) -> Result<Vec<PathBuf>> {
    let level = run.config().output.interface_level;
    let mut files = Vec::with_capacity(fields.len());
    for (k, (t, _, c)) in fields.iter().enumerate() {
        let mesh = isosurface_mesh(c, n, run.spacing(), periodic, level);
        let file = format!("{}-isosurface_{k:06}.vtp", run.name());
        write_vtp(
            &dir.join(&file),
            &mesh.vertices,
            &mesh.normals,
            &mesh.triangles,
        )?;
        files.push((*t, file));
    }
    let mut pvd = PvdCollection::new(dir.join(format!("{}-isosurface.pvd", run.name())));
    for (t, file) in &files {
        pvd.add(*t, file)?;
    }
    let mut out: Vec<PathBuf> = files.iter().map(|f| dir.join(&f.1)).collect();
    out.push(pvd.path().to_path_buf());
    Ok(out)
}

/// The coordinate of the mid-plane layer `n / 2` of an axis of `n` particles (for even `n` the
/// layer just above the box's middle).
fn mid_coordinate(n: usize, spacing: f64) -> f64 {
    (n / 2) as f64 * spacing + 0.5 * spacing
}

/// The three mid-plane slices of `c` on an `n` lattice (index `ix + n0·(iy + n1·iz)`): the xy
/// plane at `iz = n2/2` (index `ix + n0·iy`), the xz plane at `iy = n1/2` (`ix + n0·iz`) and the yz
/// plane at `ix = n0/2` (`iy + n1·iz`), each laid out as a 2D field with its first axis fastest.
fn mid_slices(c: &[f64], n: [usize; 3]) -> [Vec<f64>; 3] {
    let at = |i: usize, j: usize, k: usize| c[i + n[0] * (j + n[1] * k)];
    let (i0, j0, k0) = (n[0] / 2, n[1] / 2, n[2] / 2);
    let xy = (0..n[1])
        .flat_map(|j| (0..n[0]).map(move |i| (i, j)))
        .map(|(i, j)| at(i, j, k0))
        .collect();
    let xz = (0..n[2])
        .flat_map(|k| (0..n[0]).map(move |i| (i, k)))
        .map(|(i, k)| at(i, j0, k))
        .collect();
    let yz = (0..n[2])
        .flat_map(|k| (0..n[1]).map(move |j| (j, k)))
        .map(|(j, k)| at(i0, j, k))
        .collect();
    [xy, xz, yz]
}

/// `interface.png`: the time series' `interface` column against t on log–log axes, with a
/// t^(−1/3) guide; nothing when no row has t > 0 and an interface.
fn interface_figure(
    dir: &Path,
    times: Vec<f64>,
    interface: Vec<f64>,
    title: &str,
    y_label: &str,
) -> Result<Option<PathBuf>> {
    let pts: Vec<(f64, f64)> = times
        .into_iter()
        .zip(interface)
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .collect();
    if let Some(&mid) = pts.get(pts.len() / 2) {
        let path = dir.join("interface.png");
        loglog_png(
            &path,
            title,
            "t",
            y_label,
            &[LogLogSeries {
                label: "sphch",
                points: &pts,
                line: false,
            }],
            &[PowerLaw {
                label: "t^(-1/3)",
                slope: -1.0 / 3.0,
                through: mid,
                span: None,
            }],
        )
        .map_err(Error::Output)?;
        return Ok(Some(path));
    }
    Ok(None)
}

/// A binary run's snapshots (at least one) and its time series' `t` and `interface` columns.
fn read_binary_run(run: &RunDir) -> Result<(Vec<Snapshot>, Vec<f64>, Vec<f64>)> {
    let snapshots = run.snapshots()?;
    if snapshots.is_empty() {
        return Err(bad_input!(
            "{}: lists no snapshots",
            run.pvd_path().display()
        ));
    }
    let ts = run.timeseries()?;
    Ok((snapshots, ts.numbers("t")?, ts.numbers("interface")?))
}

/// Each snapshot's `(t, caption, c)`; an error names a snapshot without `c`.
fn labelled_fields(snapshots: &[Snapshot]) -> Result<Vec<(f64, String, &[f64])>> {
    snapshots
        .iter()
        .map(|s| Ok((s.t, format!("t = {}", s.t), s.field("c")?)))
        .collect()
}

/// The point arrays of a ternary run's components, their file-name stems and titles.
const COMPONENTS: [(&str, &str); 3] = [
    ("phi_p", "φ_P, polymer"),
    ("phi_s", "φ_S, solvent"),
    ("phi_n", "φ_N, non-solvent"),
];

/// A ternary run: `series_phi_p.png`, `series_phi_s.png`, `series_phi_n.png` (each component's
/// field at every snapshot, laid out as the binary series), and the film's composition path:
/// `film_path.csv` (`t,phi_p,phi_s,phi_n`, the mean over the initial film's rows at each
/// snapshot) drawn over the model's binodal and spinodal in `film_path.png`.
fn ternary_run_figures(dir: &Path, run: &RunDir) -> Result<Vec<PathBuf>> {
    let lattice = run.lattice_2d("figures")?;
    let (nx, ny) = (lattice.nx, lattice.ny);
    let cfg = run.config();
    let entries = run.entries()?;
    if entries.is_empty() {
        return Err(bad_input!(
            "{}: lists no snapshots",
            run.pvd_path().display()
        ));
    }
    // Read everything before writing anything.
    let mut snapshots = Vec::with_capacity(entries.len());
    for k in 0..entries.len() {
        let s = run.snapshot(k)?;
        for (name, _) in COMPONENTS {
            s.field(name)?;
        }
        snapshots.push(s);
    }
    snapshots.sort_by(|a, b| a.t.total_cmp(&b.t));
    let (rows, region) = film_rows(cfg, ny);
    let mut path = Vec::with_capacity(snapshots.len());
    let mut csv = String::from("t,phi_p,phi_s,phi_n\n");
    for s in &snapshots {
        let mean = |name: &str| -> Result<f64> {
            let f = &s.field(name)?[..rows * nx];
            Ok(f.iter().sum::<f64>() / f.len() as f64)
        };
        let (p, sv, n) = (mean("phi_p")?, mean("phi_s")?, mean("phi_n")?);
        csv.push_str(&format!("{:?},{p:?},{sv:?},{n:?}\n", s.t));
        path.push([p, n]);
    }
    let marks = crate::commands::phase_diagram::initial_compositions(cfg)?;
    let pd = crate::model::ternary_phase_diagram::TernaryPhaseDiagram::of(
        &crate::commands::phase_diagram::ternary_model(cfg, "the composition path")?.free_energy,
    );

    let px = (600 / nx.max(ny)).clamp(1, 4) as u32;
    let mut out = Vec::new();
    for (name, title) in COMPONENTS {
        let panels = snapshots
            .iter()
            .map(|s| Ok((format!("t = {}", s.t), s.field(name)?)))
            .collect::<Result<Vec<(String, &[f64])>>>()?;
        let file = dir.join(format!("series_{name}.png"));
        field_series_png(
            &file,
            &format!("{}: {title} (dark = 1)", run.name()),
            &panels,
            nx,
            ny,
            px,
            panels.len().clamp(1, 6),
        )
        .map_err(Error::Output)?;
        out.push(file);
    }
    let csv_path = dir.join("film_path.csv");
    write_atomic(&csv_path, csv.as_bytes())?;
    out.push(csv_path);
    let png = dir.join("film_path.png");
    let legend = format!(
        "mean composition of {region}, t = 0 .. {}",
        snapshots[snapshots.len() - 1].t
    );
    let (first, last) = (
        format!("t = {}", snapshots[0].t),
        format!("t = {}", snapshots[snapshots.len() - 1].t),
    );
    crate::commands::phase_diagram::diagram_png(
        &png,
        cfg,
        &pd,
        &marks,
        &path,
        [&legend, &first, &last],
    )?;
    out.push(png);
    Ok(out)
}

/// The rows of the initial film: those below band 0's `y_max` of a layered start (particles at
/// y = (j + ½)·spacing), else every row; and how to name them.
fn film_rows(cfg: &crate::config::SceneConfig, ny: usize) -> (usize, String) {
    if let crate::config::InitialConfig::TernaryLayers(l) = &cfg.initial {
        if let Some(top) = l.layers[0].y_max {
            let rows = (0..ny)
                .filter(|&j| (j as f64 + 0.5) * cfg.domain.spacing < top)
                .count()
                .max(1);
            return (rows, format!("the film (y < {top})"));
        }
    }
    (ny, "the box".to_string())
}

/// Across a free surface: the row-averaged profile c̄(y) at every snapshot (profile.png), and
/// the top polymer-rich layer (layers.csv): the crest of the highest band whose row mean exceeds
/// ½, and whether that row is unbroken (its smallest c above ½) — the paper's "first layer
/// remains" check.
/// In 3D a "row" is a whole layer of constant z (`nx` = its sites, `ny` = the layers), and
/// `axis` names the last axis in the chart and the csv's header.
fn layer_figures(
    dir: &Path,
    fields: &[(f64, String, &[f64])],
    nx: usize,
    ny: usize,
    spacing: f64,
    axis: &str,
) -> Result<Vec<PathBuf>> {
    let mut profiles = Vec::new();
    let mut csv = format!("t,{axis}_top_layer,row_mean,row_min\n");
    for (t, label, c) in fields {
        let rows: Vec<(f64, f64)> = (0..ny)
            .map(|iy| {
                let row = &c[iy * nx..(iy + 1) * nx];
                let mean = row.iter().sum::<f64>() / nx as f64;
                (mean, row.iter().copied().fold(f64::INFINITY, f64::min))
            })
            .collect();
        let y = |iy: usize| (iy as f64 + 0.5) * spacing;
        // From the top, the first row whose mean exceeds ½, then down to the layer's crest.
        let top = rows.iter().rposition(|r| r.0 > 0.5).map(|mut k| {
            while k > 0 && rows[k - 1].0 > rows[k].0 {
                k -= 1;
            }
            k
        });
        match top {
            Some(top) => csv.push_str(&format!("{t},{},{},{}\n", y(top), rows[top].0, rows[top].1)),
            None => csv.push_str(&format!("{t},,,\n")),
        }
        let points: Vec<(f64, f64)> = rows
            .iter()
            .enumerate()
            .map(|(iy, r)| (y(iy), r.0))
            .collect();
        profiles.push((label.clone(), points));
    }
    let layers = dir.join("layers.csv");
    write_atomic(&layers, csv.as_bytes())?;
    let series: Vec<LogLogSeries> = profiles
        .iter()
        .map(|(l, p)| LogLogSeries {
            label: l,
            points: p,
            line: true,
        })
        .collect();
    let path = dir.join("profile.png");
    lines_png(
        &path,
        "Row-averaged concentration across the free surfaces",
        axis,
        if axis == "z" {
            "mean of c over x and y"
        } else {
            "mean of c over x"
        },
        &series,
    )
    .map_err(Error::Output)?;
    Ok(vec![path, layers])
}

/// The study's charts, one set per kernel reading (in the order the CSV lists them): for each
/// comparison time T, `accuracy_t{T}.png` (error against wall time, every method) and
/// `accuracy_dt_t{T}.png` (error against Δt for the fixed-step methods, with slope-1 and slope-2
/// guides and the reference's own error). The first kernel's files have no suffix; the others add the
/// kernel's name, `accuracy_t50_wide_h_3_1.png`.
fn accuracy_figure(dir: &Path) -> Result<Vec<PathBuf>> {
    let csv = read_study_csv(&dir.join("accuracy.csv"))?;
    let (kernel, method, order) = (
        csv.texts("kernel")?,
        csv.texts("method")?,
        csv.texts("order")?,
    );
    let wall = csv.numbers("wall_s")?;
    let parameter = csv.numbers("parameter")?;
    let error_cols: Vec<&str> = csv
        .columns()
        .iter()
        .filter(|h| h.starts_with("error_c_t"))
        .map(String::as_str)
        .collect();
    let mut kernels: Vec<&str> = Vec::new();
    for k in &kernel {
        if !kernels.contains(k) {
            kernels.push(k);
        }
    }
    let suffixes = kernel_suffixes(&kernels);
    let label_of = |r: usize| {
        if method[r].contains("fixed") {
            format!("{} order {}", method[r], order[r])
        } else {
            method[r].to_string()
        }
    };
    // Rows whose parameter is a fixed step.
    let fixed_step = |r: usize| method[r].contains("fixed") || method[r] == "explicit";
    let mut out = Vec::new();
    for name in error_cols {
        let t = name.trim_start_matches("error_c_t");
        let errors = csv.numbers(name)?;
        // Orders are read against the extrapolated reference where the study wrote it.
        let extrapolated_name = format!("extrapolated_{name}");
        let (dt_errors, dt_against) = if csv.has_column(&extrapolated_name) {
            (
                csv.numbers(&extrapolated_name)?,
                "the extrapolated reference 2 c(0.001) − c(0.002)",
            )
        } else {
            (errors.clone(), "explicit Δt = 0.001")
        };
        for (&k, suffix) in kernels.iter().zip(&suffixes) {
            let rows = (0..csv.len()).filter(|&r| kernel[r] == k);
            let wall_groups = group(
                rows.clone()
                    .filter(|&r| !method[r].contains("reference"))
                    .map(|r| (label_of(r), (wall[r], errors[r]))),
            );
            let path = dir.join(format!("accuracy_t{t}{suffix}.png"));
            loglog_png(
                &path,
                &format!("Pattern error at T = {t} against wall time ({k})"),
                "wall time (s)",
                "‖c − c_ref‖ / ‖c_ref − ⟨c_ref⟩‖",
                &as_series(&wall_groups),
                &[],
            )
            .map_err(Error::Output)?;
            out.push(path);

            let dt_groups = group(
                rows.clone()
                    .filter(|&r| fixed_step(r))
                    .map(|r| (label_of(r), (parameter[r], dt_errors[r]))),
            );
            let pts = dt_groups
                .iter()
                .flat_map(|g| g.1.iter().copied())
                .filter(|&(x, y)| x.is_finite() && y.is_finite() && x > 0.0 && y > 0.0);
            // Slope guides from the smallest error, a factor 3 below it, each over two decades
            // of error.
            let anchor = pts.min_by(|a, b| a.1.total_cmp(&b.1));
            let mut lines = Vec::new();
            if let Some((x, y)) = anchor {
                for (label, slope, decades) in [("slope 1", 1.0, 2.0), ("slope 2", 2.0, 1.0)] {
                    lines.push(PowerLaw {
                        label,
                        slope,
                        through: (x, y / 3.0),
                        span: Some((x, x * 10f64.powf(decades))),
                    });
                }
            }
            let floor = rows
                .clone()
                .find(|&r| method[r].contains("reference"))
                .map(|r| dt_errors[r]);
            if let Some(floor) = floor.filter(|v| v.is_finite() && *v > 0.0) {
                lines.push(PowerLaw {
                    label: "the reference's own error",
                    slope: 0.0,
                    through: (1.0, floor),
                    span: None,
                });
            }
            let path = dir.join(format!("accuracy_dt_t{t}{suffix}.png"));
            loglog_png(
                &path,
                &format!("Pattern error at T = {t} against the step ({k})"),
                "Δt",
                &format!("error against {dt_against}"),
                &as_series(&dt_groups),
                &lines,
            )
            .map_err(Error::Output)?;
            out.push(path);
        }
    }
    Ok(out)
}

/// Points by label, labels in order of first appearance.
fn group(points: impl Iterator<Item = (String, (f64, f64))>) -> Vec<(String, Vec<(f64, f64)>)> {
    let mut groups: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (label, p) in points {
        match groups.iter_mut().find(|g| g.0 == label) {
            Some(g) => g.1.push(p),
            None => groups.push((label, vec![p])),
        }
    }
    groups
}

fn as_series(groups: &[(String, Vec<(f64, f64)>)]) -> Vec<LogLogSeries<'_>> {
    groups
        .iter()
        .map(|g| LogLogSeries {
            label: &g.0,
            points: &g.1,
            line: true,
        })
        .collect()
}

/// File-name suffixes of the kernels: none for the first, `_` and the name's letters and digits
/// (other characters as `_`) for the others, with a number added where two would coincide.
fn kernel_suffixes(kernels: &[&str]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (i, k) in kernels.iter().enumerate() {
        if i == 0 {
            out.push(String::new());
            continue;
        }
        let mut slug = String::new();
        for ch in k.chars() {
            if ch.is_ascii_alphanumeric() {
                slug.push(ch.to_ascii_lowercase());
            } else if !slug.is_empty() && !slug.ends_with('_') {
                slug.push('_');
            }
        }
        let slug = slug.trim_end_matches('_');
        let mut suffix = format!("_{}", if slug.is_empty() { "kernel" } else { slug });
        if out.contains(&suffix) {
            suffix = format!("{suffix}_{}", i + 1);
        }
        out.push(suffix);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{kernel_suffixes, mid_coordinate, mid_slices};

    #[test]
    fn mid_slices_cut_each_axis_at_its_middle() {
        // c = i + 100 j + 10⁴ k on 5 × 4 × 7: every value says where it came from.
        let n = [5, 4, 7];
        let c: Vec<f64> = (0..5 * 4 * 7)
            .map(|m| (m % 5) as f64 + 100.0 * (m / 5 % 4) as f64 + 1e4 * (m / 20) as f64)
            .collect();
        let [xy, xz, yz] = mid_slices(&c, n);
        assert_eq!((xy.len(), xz.len(), yz.len()), (20, 35, 28));
        for j in 0..4 {
            for i in 0..5 {
                assert_eq!(xy[i + 5 * j], i as f64 + 100.0 * j as f64 + 3e4);
            }
        }
        for k in 0..7 {
            for i in 0..5 {
                assert_eq!(xz[i + 5 * k], i as f64 + 200.0 + 1e4 * k as f64);
            }
            for j in 0..4 {
                assert_eq!(yz[j + 4 * k], 2.0 + 100.0 * j as f64 + 1e4 * k as f64);
            }
        }
        assert_eq!(mid_coordinate(7, 1.0), 3.5, "the middle particle of 7");
        assert_eq!(mid_coordinate(4, 0.5), 1.25, "just above the middle of 4");
    }

    #[test]
    fn kernels_after_the_first_name_their_files() {
        assert_eq!(
            kernel_suffixes(&["support 3.1", "wide (h = 3.1)", "Wide-h-3.1", "()"]),
            ["", "_wide_h_3_1", "_wide_h_3_1_3", "_kernel"]
        );
    }
}
