//! The one reader of a run directory, as `sphch run` writes it: `config.toml` (the resolved
//! scene), `<name>.pvd` and its `.vti` snapshots (`.vtu` in runs of older versions),
//! `timeseries.csv`. `analyze`, `figures`, `compare` and `resume` read runs through [`RunDir`] and
//! nothing else.
//!
//! A `.vti` snapshot is a grid: it must be the scene's lattice (counts, and origin and spacing to
//! the f32 precision the file holds), and its point order is the particles' order. A `.vtu`
//! snapshot's point data (and a particle `.vtp`'s scalars) are placed on the scene's lattice by
//! each point's position, never by the order of the points in the file: a point must lie within
//! [`POSITION_TOLERANCE`] spacings of a lattice site, and every site must get exactly one point.
//! Anything missing, malformed, truncated or foreign is bad input (exit code 2) and the error
//! names the file, and the line for a text file.

use std::cell::OnceCell;
use std::path::{Path, PathBuf};

use super::csv::{read_csv, read_csv_rows, CsvTable};
use super::pvd::PvdCollection;
use super::vti::{not_a_snapshot, read_vti, ImageGrid};
use super::vtk::PointData;
use super::vtp::read_particles_vtp;
use super::vtu::read_vtu;
use super::{malformed, read_text, OutputError};
use crate::bad_input;
use crate::config::{self, SceneConfig};
use crate::error::Result;
use crate::geometry::Boundary;

/// The columns of `timeseries.csv`, in order.
pub const TIMESERIES_COLUMNS: [&str; 12] = [
    "step",
    "t",
    "dt",
    "energy",
    "mass",
    "interface",
    "c_min",
    "c_max",
    "wall_s",
    "rejected",
    "solver_iterations",
    "newton_iterations",
];

/// The columns of a ternary run's `timeseries.csv`: each species' mass and the fractions' ranges
/// in place of `mass`, `interface`, `c_min`, `c_max`.
pub const TERNARY_TIMESERIES_COLUMNS: [&str; 15] = [
    "step",
    "t",
    "dt",
    "energy",
    "mass_p",
    "mass_n",
    "phi_p_min",
    "phi_p_max",
    "phi_n_min",
    "phi_n_max",
    "phi_s_min",
    "wall_s",
    "rejected",
    "solver_iterations",
    "newton_iterations",
];

/// The columns of a scene's `timeseries.csv`.
pub fn timeseries_columns(cfg: &SceneConfig) -> &'static [&'static str] {
    if cfg.model.is_ternary() {
        &TERNARY_TIMESERIES_COLUMNS
    } else {
        &TIMESERIES_COLUMNS
    }
}

/// Runs written before `newton_iterations` existed have the first 11 columns; resume keeps them.
pub(crate) const LEGACY_COLUMNS: usize = 11;

/// File names inside a run directory.
pub(crate) const CONFIG_FILE: &str = "config.toml";
pub(crate) const TIMESERIES_FILE: &str = "timeseries.csv";

/// How far (in spacings) a snapshot point may lie from its lattice site.
pub(crate) const POSITION_TOLERANCE: f64 = 1e-6;

/// A run directory opened for reading: its scene is parsed, the rest is read on demand.
#[derive(Debug)]
pub struct RunDir {
    dir: PathBuf,
    config: SceneConfig,
    pvd: OnceCell<PvdCollection>,
}

/// The lattice of a 2D run: `nx × ny` particles, `spacing` apart, and which axes are periodic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice2d {
    pub nx: usize,
    pub ny: usize,
    pub spacing: f64,
    pub periodic: [bool; 2],
}

/// One snapshot, its point data placed on the lattice (index `i0 + n0·(i1 + n1·i2)`, the order of
/// the scene's particles).
#[derive(Clone, Debug)]
pub struct Snapshot {
    pub t: f64,
    pub path: PathBuf,
    /// Every point-data array of the file, in file order, on the lattice.
    pub fields: Vec<(String, Vec<f64>)>,
}

impl Snapshot {
    /// The field `name`, or an error naming the file.
    pub fn field(&self, name: &str) -> Result<&[f64]> {
        self.fields
            .iter()
            .find(|f| f.0 == name)
            .map(|f| f.1.as_slice())
            .ok_or_else(|| bad_input!("{}: no point field `{name}`", self.path.display()))
    }
}

impl RunDir {
    /// Open `dir` and parse its `config.toml` (exit 2 if the directory or the scene is missing
    /// or not valid).
    pub fn open(dir: &Path) -> Result<RunDir> {
        if !dir.is_dir() {
            return Err(bad_input!("{}: no such run directory", dir.display()));
        }
        let path = dir.join(CONFIG_FILE);
        let text = read_text(&path).map_err(|e| {
            bad_input!("{e}; a run directory written by `sphch run` holds the scene it ran")
        })?;
        let config = config::parse(&text, &path.display().to_string(), &[])?;
        Ok(RunDir {
            dir: dir.to_path_buf(),
            config,
            pvd: OnceCell::new(),
        })
    }

    /// The resolved scene of `config.toml`.
    pub fn config(&self) -> &SceneConfig {
        &self.config
    }

    pub(crate) fn config_path(&self) -> PathBuf {
        self.dir.join(CONFIG_FILE)
    }

    /// The run's name (snapshot and collection file names).
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// Particles per axis.
    pub fn counts(&self) -> &[usize] {
        &self.config.domain.particles
    }

    /// The lattice spacing L0.
    pub fn spacing(&self) -> f64 {
        self.config.domain.spacing
    }

    /// Per axis, whether it is periodic (otherwise a free surface).
    pub fn periodic(&self) -> Vec<bool> {
        self.config
            .domain
            .boundary
            .iter()
            .map(|b| *b == Boundary::Periodic)
            .collect()
    }

    /// The lattice of a 2D run, or an error naming `config.toml` if the run is not 2D (`what`
    /// needs a 2D run).
    pub(crate) fn lattice_2d(&self, what: &str) -> Result<Lattice2d> {
        match (self.counts(), &self.periodic()[..]) {
            (&[nx, ny], &[px, py]) => Ok(Lattice2d {
                nx,
                ny,
                spacing: self.spacing(),
                periodic: [px, py],
            }),
            (c, _) => Err(bad_input!(
                "{}: key `domain.particles` = {c:?}: {what} needs a 2D run (`domain.particles = [nx, ny]`), this one has {} axes; {what} in 3D is not built yet",
                self.config_path().display(),
                c.len()
            )),
        }
    }

    /// `<dir>/<name>.pvd`.
    pub(crate) fn pvd_path(&self) -> PathBuf {
        self.dir.join(format!("{}.pvd", self.config.name))
    }

    /// The snapshot collection, read once.
    pub fn collection(&self) -> Result<&PvdCollection> {
        if let Some(c) = self.pvd.get() {
            return Ok(c);
        }
        let c = PvdCollection::load(&self.pvd_path())?;
        Ok(self.pvd.get_or_init(|| c))
    }

    /// The collection's entries `(t, file relative to the directory)`, in file order.
    pub fn entries(&self) -> Result<&[(f64, String)]> {
        Ok(self.collection()?.entries())
    }

    /// Snapshot `k` of the collection, on the lattice (see the module doc).
    pub fn snapshot(&self, k: usize) -> Result<Snapshot> {
        let entries = self.entries()?;
        let (t, file) = entries.get(k).ok_or_else(|| {
            bad_input!(
                "{}: lists {} snapshots, snapshot {k} was asked for",
                self.pvd_path().display(),
                entries.len()
            )
        })?;
        let mut path = self.dir.join(file);
        // A run off the lattice lists its particles; the analyses read their image on the box's
        // grid, written beside them.
        if !self.config.lattice_scene() && path.extension().is_some_and(|e| e == "vtp") {
            path.set_extension("vti");
        }
        let fields = read_on_lattice(&path, self.counts(), self.spacing())?;
        Ok(Snapshot {
            t: *t,
            path,
            fields,
        })
    }

    /// Every snapshot of the collection, in its order.
    pub fn snapshots(&self) -> Result<Vec<Snapshot>> {
        (0..self.entries()?.len())
            .map(|k| self.snapshot(k))
            .collect()
    }

    pub(crate) fn timeseries_path(&self) -> PathBuf {
        self.dir.join(TIMESERIES_FILE)
    }

    /// `timeseries.csv`, with a column `t` and every cell checked to be a number; columns by name with
    /// [`CsvTable::numbers`].
    pub fn timeseries(&self) -> Result<CsvTable> {
        let table = read_csv(&self.timeseries_path())?;
        table.numbers("t")?;
        table.check_numeric()?;
        Ok(table)
    }

    /// What a resume keeps of `timeseries.csv`: the header is [`TIMESERIES_COLUMNS`] (or its
    /// first [`LEGACY_COLUMNS`], written by older versions) and the first `rows` rows are complete
    /// and numeric (later lines are dropped by the resume unread). Returns how many columns it has.
    pub(crate) fn check_timeseries_rows(&self, rows: usize) -> Result<usize> {
        let path = self.timeseries_path();
        let table = read_csv_rows(&path, Some(rows))?;
        let n = table.columns().len();
        let expected = timeseries_columns(&self.config);
        let legacy = !self.config.model.is_ternary() && n == LEGACY_COLUMNS;
        if !(n == expected.len() || legacy) || table.columns() != &expected[..n] {
            return Err(malformed(
                &path,
                Some(1),
                format!(
                    "header is `{}`, expected `{}`",
                    table.columns().join(","),
                    expected.join(",")
                ),
            )
            .into());
        }
        if table.len() < rows {
            return Err(bad_input!(
                "{}: {} complete rows, the checkpoint counts {rows}; the time series does not match the checkpoint",
                path.display(),
                table.len()
            ));
        }
        table.check_numeric()?;
        Ok(n)
    }
}

/// A study's CSV (`accuracy.csv`): columns by name, every error naming the file and line.
pub(crate) fn read_study_csv(path: &Path) -> Result<CsvTable> {
    Ok(read_csv(path)?)
}

/// The point arrays of the snapshot file `path`, on the lattice of `counts` × `spacing`, by its
/// extension: a `.vti` must be that lattice's grid, a `.vtu` (and the scalars of a particle
/// `.vtp`) is placed by position ([`place_on_lattice`]). A value that is not finite is refused,
/// naming the file and the site.
fn read_on_lattice(
    path: &Path,
    counts: &[usize],
    spacing: f64,
) -> std::result::Result<PointData, OutputError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("vti") => {
            let (grid, arrays) = read_vti(path)?;
            let lattice = ImageGrid::lattice(counts, spacing);
            lattice.check_file_grid(path, &grid)?;
            for (name, values) in &arrays {
                if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                    let p = lattice.position(k);
                    return Err(malformed(
                        path,
                        None,
                        format!(
                            "point field `{name}` is {} at point {k} ({}, {}, {})",
                            values[k], p[0], p[1], p[2]
                        ),
                    ));
                }
            }
            Ok(arrays)
        }
        Some("vtu") => {
            let (points, arrays) = read_vtu(path)?;
            place_on_lattice(path, &points, arrays, counts, spacing)
        }
        Some("vtp") => {
            let (points, scalars, _, _) = read_particles_vtp(path)?;
            place_on_lattice(path, &points, scalars, counts, spacing)
        }
        _ => Err(not_a_snapshot(path)),
    }
}

/// Place a `.vtu` (or particle `.vtp`) snapshot's point arrays on the lattice of `counts` ×
/// `spacing` (particle `(i0, i1, ..)` at `((i0 + ½)·spacing, ..)`, axis 0 fastest) by each
/// point's position. Refused,
/// naming `path`: a point count other than the lattice's, an array of another length, a point
/// off the lattice (by more than [`POSITION_TOLERANCE`] spacings, outside the box, or with a
/// coordinate along an axis the lattice lacks), two points on one site, a site without a point,
/// and a value that is not finite.
fn place_on_lattice(
    path: &Path,
    points: &[[f64; 3]],
    arrays: PointData,
    counts: &[usize],
    spacing: f64,
) -> std::result::Result<PointData, OutputError> {
    let n: usize = counts.iter().product();
    let bad = |msg: String| malformed(path, None, msg);
    let shape = counts
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(" × ");
    if points.len() != n {
        return Err(bad(format!(
            "{} points, the scene has {shape} = {n} particles",
            points.len()
        )));
    }
    for (name, values) in &arrays {
        if values.len() != n {
            return Err(bad(format!(
                "point field `{name}` has {} values for {n} points",
                values.len()
            )));
        }
    }
    let tol = POSITION_TOLERANCE;
    let mut site_of = Vec::with_capacity(n);
    let mut taken = vec![usize::MAX; n];
    for (k, p) in points.iter().enumerate() {
        let mut site = 0usize;
        let mut stride = 1usize;
        for (a, x) in p.iter().enumerate() {
            let on_axis = match counts.get(a) {
                Some(&len) => {
                    let s = x / spacing - 0.5;
                    let i = s.round();
                    let ok = (s - i).abs() <= tol && i >= 0.0 && i < len as f64;
                    if ok {
                        site += i as usize * stride;
                        stride *= len;
                    }
                    ok
                }
                None => x.abs() <= tol * spacing,
            };
            if !on_axis {
                return Err(bad(format!(
                    "point {k} at ({}, {}, {}) is not a particle of the {shape} lattice with spacing {spacing}",
                    p[0], p[1], p[2]
                )));
            }
        }
        if taken[site] != usize::MAX {
            return Err(bad(format!(
                "points {} and {k} both sit at ({}, {}, {})",
                taken[site], p[0], p[1], p[2]
            )));
        }
        taken[site] = k;
        site_of.push(site);
    }
    // n points on n sites without a repeat cover every site; kept as a check of the above.
    if let Some(site) = taken.iter().position(|&k| k == usize::MAX) {
        return Err(bad(format!("no point at lattice site {site}")));
    }
    arrays
        .into_iter()
        .map(|(name, values)| {
            let mut placed = vec![0.0; n];
            for (k, v) in values.into_iter().enumerate() {
                if !v.is_finite() {
                    let p = points[k];
                    return Err(bad(format!(
                        "point field `{name}` is {v} at point {k} ({}, {}, {})",
                        p[0], p[1], p[2]
                    )));
                }
                placed[site_of[k]] = v;
            }
            Ok((name, placed))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(nx: usize, ny: usize, spacing: f64) -> Vec<[f64; 3]> {
        (0..nx * ny)
            .map(|k| {
                [
                    ((k % nx) as f64 + 0.5) * spacing,
                    ((k / nx) as f64 + 0.5) * spacing,
                    0.0,
                ]
            })
            .collect()
    }

    /// A deterministic permutation of 0..n (a full-period linear congruential walk).
    fn shuffled(n: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..n).collect();
        let mut state = 12345u64;
        for i in (1..n).rev() {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let j = (state >> 33) as usize % (i + 1);
            order.swap(i, j);
        }
        order
    }

    #[test]
    fn shuffled_points_are_read_back_onto_the_lattice() {
        let (nx, ny, h) = (7, 5, 0.5);
        let sites = lattice(nx, ny, h);
        let c: Vec<f64> = (0..nx * ny).map(|k| k as f64 / 100.0).collect();
        let mu: Vec<f64> = (0..nx * ny).map(|k| -(k as f64)).collect();
        let order = shuffled(nx * ny);
        assert_ne!(order, (0..nx * ny).collect::<Vec<_>>());
        let points: Vec<[f64; 3]> = order.iter().map(|&k| sites[k]).collect();
        let pc: Vec<f64> = order.iter().map(|&k| c[k]).collect();
        let pmu: Vec<f64> = order.iter().map(|&k| mu[k]).collect();

        // Through a real file and the reader of run directories.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.vtu");
        crate::io::write_vtu(&path, &points, &[("c", &pc), ("mu", &pmu)]).unwrap();
        let (p, arrays) = read_vtu(&path).unwrap();
        let placed = place_on_lattice(&path, &p, arrays, &[nx, ny], h).unwrap();
        assert_eq!(placed[0], ("c".to_string(), c.clone()));
        assert_eq!(placed[1], ("mu".to_string(), mu.clone()));

        // A particle .vtp of the same points: its scalars are placed, its vectors left out.
        let path = dir.path().join("s.vtp");
        let ids: Vec<u64> = order.iter().map(|&k| k as u64).collect();
        let v: Vec<[f64; 3]> = order.iter().map(|&k| [k as f64, 0.0, 0.0]).collect();
        crate::io::write_particles_vtp(
            &path,
            &points,
            &[("c", &pc), ("mu", &pmu)],
            &[("velocity", &v)],
            &ids,
        )
        .unwrap();
        let placed = read_on_lattice(&path, &[nx, ny], h).unwrap();
        assert_eq!(placed, vec![("c".to_string(), c), ("mu".to_string(), mu)]);
        let err = read_on_lattice(&path, &[nx, ny + 1], h)
            .unwrap_err()
            .to_string();
        assert!(err.contains("s.vtp") && err.contains("35 points"), "{err}");
    }

    /// A .vti is read back bitwise in the particles' order; a grid other than the scene's, a value
    /// that is not finite and a file of another kind are refused naming the file.
    #[test]
    fn a_vti_snapshot_is_the_lattice_or_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (counts, h) = ([4, 3, 2], 0.3);
        let lattice = crate::geometry::Lattice::new(
            counts.to_vec(),
            h,
            vec![
                Boundary::Periodic,
                Boundary::Periodic,
                Boundary::FreeSurface,
            ],
        );
        let c: Vec<f64> = (0..24).map(|k| (k as f64).sqrt() / 7.0).collect();
        let path = dir.path().join("s.vti");
        let grid = ImageGrid::lattice(&lattice.counts, lattice.spacing);
        crate::io::write_vti(&path, &grid, &[("c", &c)]).unwrap();
        assert_eq!(grid.positions()[17], lattice.position(17));
        let fields = read_on_lattice(&path, &counts, h).unwrap();
        assert_eq!(fields, vec![("c".to_string(), c.clone())]);

        let refused =
            |counts: &[usize], h: f64| read_on_lattice(&path, counts, h).unwrap_err().to_string();
        assert!(refused(&[4, 3, 2], 0.30001).contains("spacing"));
        assert!(refused(&[4, 6], h).contains("a 4 × 3 × 2 grid, the scene's lattice is 4 × 6 × 1"));
        let mut bad = c.clone();
        bad[5] = f64::INFINITY;
        crate::io::write_vti(&path, &grid, &[("c", &bad)]).unwrap();
        let err = refused(&counts, h);
        assert!(
            err.contains("s.vti") && err.contains("`c` is inf at point 5"),
            "{err}"
        );
        let other = dir.path().join("s.csv");
        std::fs::write(&other, "x,c\n").unwrap();
        let err = read_on_lattice(&other, &counts, h).unwrap_err().to_string();
        assert!(
            err.contains("s.csv") && err.contains("not a snapshot file"),
            "{err}"
        );
    }

    #[test]
    fn off_lattice_duplicate_missing_and_nan_are_refused() {
        let path = Path::new("snap.vtu");
        let sites = lattice(3, 2, 1.0);
        let c = vec![0.5; 6];
        let place = |p: &[[f64; 3]], c: &[f64]| {
            place_on_lattice(path, p, vec![("c".into(), c.to_vec())], &[3, 2], 1.0)
                .map_err(|e| e.to_string())
        };
        assert!(place(&sites, &c).is_ok());
        let mut p = sites.clone();
        p[2][0] += 1e-7; // within tolerance
        assert!(place(&p, &c).is_ok());
        for (k, x, what) in [
            (2, [1.5 + 1e-3, 0.5, 0.0], "not a particle"),
            (2, [3.5, 0.5, 0.0], "not a particle"),
            (2, [-0.5, 0.5, 0.0], "not a particle"),
            (2, [1.5, 0.5, 0.25], "not a particle"),
            (2, [f64::NAN, 0.5, 0.0], "not a particle"),
            (2, [0.5, 0.5, 0.0], "both sit at"),
        ] {
            let mut p = sites.clone();
            p[k] = x;
            let err = place(&p, &c).unwrap_err();
            assert!(
                err.contains(what) && err.contains("snap.vtu"),
                "{x:?}: {err}"
            );
        }
        assert!(place(&sites[..5], &c[..5])
            .unwrap_err()
            .contains("5 points"));
        assert!(place(&sites, &c[..5]).unwrap_err().contains("5 values"));
        let mut bad = c.clone();
        bad[4] = f64::NAN;
        assert!(place(&sites, &bad).unwrap_err().contains("NaN"));
    }
}
