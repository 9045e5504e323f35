//! The driver: builds the scene, picks the time stepper, advances to every output time and writes
//! the run directory (config.toml, timeseries.csv, VTK snapshots and their .pvd collection,
//! checkpoint.bin). `resume` continues a run from its checkpoint; both stop cleanly on SIGINT or
//! SIGTERM (see `interrupt`).

use crate::bad_input;
use crate::checkpoint::{self, Checkpoint};
use crate::config::{self, SceneConfig, Scheme};
use crate::diagnostics;
use crate::error::{Error, Result};
use crate::integrate::ternary::{check_simplex, TernaryConvexSplitting};
use crate::integrate::{
    self, auto, convex_splitting::ConvexSplitting, explicit::Explicit, semi_implicit::SemiImplicit,
    TimeStepper,
};
use crate::interrupt;
use crate::io::{
    truncate_csv_rows, write_atomic, write_particles_vtp, write_vti, CsvWriter, ImageGrid,
    PvdCollection, RunDir,
};
use crate::scene::{Particles, Scene, TernaryScene};
use crate::stability;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The columns of `timeseries.csv`.
pub use crate::io::rundir::TIMESERIES_COLUMNS as COLUMNS;

#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output directory; `None` = `runs/<name>/` (a fresh name if that holds a run).
    pub out: Option<PathBuf>,
    /// Overwrite a directory that holds a run; run an explicit step above the stability limit.
    pub force: bool,
}

#[derive(Clone, Debug)]
pub struct RunSummary {
    pub dir: PathBuf,
    pub steps: u64,
    pub rejected: u64,
    pub t: f64,
    pub wall_s: f64,
    pub energy: f64,
    /// The range of c (binary) or of φ_P (ternary), named by `range_of`.
    pub c_min: f64,
    pub c_max: f64,
    pub range_of: &'static str,
    /// Nonlinear solves of this process that ended at round-off stagnation instead of at
    /// `solver.newton_tol` (not kept across a resume).
    pub stalled_solves: u64,
}

/// A directory holds a run if it has a config.toml or timeseries.csv.
fn holds_run(dir: &Path) -> bool {
    dir.join("config.toml").exists() || dir.join("timeseries.csv").exists()
}

fn choose_dir(cfg: &SceneConfig, opts: &RunOptions) -> Result<PathBuf> {
    match &opts.out {
        Some(d) => {
            if holds_run(d) && !opts.force {
                return Err(bad_input!(
                    "{} already holds a run; choose another --out, or pass --force to overwrite it",
                    d.display()
                ));
            }
            Ok(d.clone())
        }
        None => {
            let base = PathBuf::from("runs").join(&cfg.name);
            if !holds_run(&base) {
                return Ok(base);
            }
            (2..)
                .map(|k| PathBuf::from("runs").join(format!("{}-{k}", cfg.name)))
                .find(|d| !holds_run(d))
                .ok_or_else(|| bad_input!("no free run directory"))
        }
    }
}

/// Sorted output times: rows every `output.every`, snapshots at `vtk_every` multiples and `vtk_times`,
/// both always at 0 and t_end. Each entry: (t, write a row, write a snapshot).
pub fn output_schedule(cfg: &SceneConfig) -> Vec<(f64, bool, bool)> {
    let t_end = cfg.time.t_end;
    let mut events: Vec<(f64, bool, bool)> = vec![(0.0, true, true), (t_end, true, true)];
    let grid = |every: f64| -> Vec<f64> {
        let n = (t_end / every).floor() as u64;
        (1..=n)
            .map(|k| k as f64 * every)
            .filter(|&t| t < t_end * (1.0 - 1e-12))
            .collect()
    };
    events.extend(grid(cfg.output.every).into_iter().map(|t| (t, true, false)));
    if let Some(v) = cfg.output.vtk_every {
        events.extend(grid(v).into_iter().map(|t| (t, false, true)));
    }
    events.extend(cfg.output.vtk_times.iter().map(|&t| (t, false, true)));
    events.sort_by(|a, b| a.0.partial_cmp(&b.0).expect("finite times"));
    let mut merged: Vec<(f64, bool, bool)> = Vec::with_capacity(events.len());
    for e in events {
        match merged.last_mut() {
            Some(last) if (e.0 - last.0).abs() <= 1e-9 * t_end.max(1.0) => {
                // A time within the resolution of t_end is t_end: the run ends there.
                if e.0 == t_end {
                    last.0 = t_end;
                }
                last.1 |= e.1;
                last.2 |= e.2;
            }
            _ => merged.push(e),
        }
    }
    merged
}

/// The stepper the scene asks for (`"auto"`: the scheme it picks, see `integrate::auto`).
pub fn stepper<'a>(scene: &'a Scene, c: &[f64]) -> Result<Box<dyn TimeStepper + 'a>> {
    Ok(match &scene.config.time.scheme {
        Scheme::Explicit(e) => Box::new(Explicit::new(scene, e.dt)),
        Scheme::SemiImplicit(s) => Box::new(SemiImplicit::new(scene, s, &scene.config.solver, c)?),
        Scheme::ConvexSplitting(s) => {
            Box::new(ConvexSplitting::new(scene, s, &scene.config.solver)?)
        }
        Scheme::Auto(a) => {
            match auto::AutoChoice::of(&*scene.free_energy, &scene.mobility_law).picked {
                auto::Picked::SemiImplicit => {
                    Box::new(SemiImplicit::new(scene, a, &scene.config.solver, c)?)
                }
                auto::Picked::ConvexSplitting => {
                    Box::new(ConvexSplitting::new(scene, &a.step, &scene.config.solver)?)
                }
            }
        }
    })
}

/// What the driver needs of a scene's model: the binary one (`Scene`, one field c) or the ternary
/// one (`TernaryScene`, the 2N vector of φ_P then φ_N). Everything else it does is the same.
trait Model {
    fn particles(&self) -> &Particles;
    fn stepper(&self, c: &[f64]) -> Result<Box<dyn TimeStepper + '_>>;
    fn columns(&self) -> &'static [&'static str];
    /// At an output time: the field checked (a failure names the step and time), its energy and
    /// the row's model columns (those between `energy` and `wall_s`).
    fn measure(&self, c: &[f64], step: u64, t: f64) -> Result<Measured>;
    /// A snapshot's point data.
    fn snapshot(&self, c: &[f64]) -> Vec<(&'static str, Vec<f64>)>;
}

struct Measured {
    energy: f64,
    columns: Vec<f64>,
    range: (f64, f64),
    range_of: &'static str,
}

impl Model for Scene {
    fn particles(&self) -> &Particles {
        self
    }

    fn stepper(&self, c: &[f64]) -> Result<Box<dyn TimeStepper + '_>> {
        stepper(self, c)
    }

    fn columns(&self) -> &'static [&'static str] {
        &COLUMNS
    }

    fn measure(&self, c: &[f64], step: u64, t: f64) -> Result<Measured> {
        let (c_min, c_max) = integrate::check_field(c, self.free_energy.is_logarithmic(), step, t)?;
        let mut lc = vec![0.0; c.len()];
        Ok(Measured {
            energy: diagnostics::energy(self, c, &mut lc),
            columns: vec![
                diagnostics::mass(self, c),
                diagnostics::interface_length(self, c, self.config.output.interface_level),
                c_min,
                c_max,
            ],
            range: (c_min, c_max),
            range_of: "c",
        })
    }

    fn snapshot(&self, c: &[f64]) -> Vec<(&'static str, Vec<f64>)> {
        let (mut lc, mut mu) = (vec![0.0; c.len()], vec![0.0; c.len()]);
        integrate::chemical_potential(self, c, &mut lc, &mut mu);
        vec![("c", c.to_vec()), ("mu", mu)]
    }
}

impl Model for TernaryScene {
    fn particles(&self) -> &Particles {
        self
    }

    fn stepper(&self, _c: &[f64]) -> Result<Box<dyn TimeStepper + '_>> {
        Ok(Box::new(TernaryConvexSplitting::for_scene(
            self,
            &self.config.time.scheme,
            &self.config.solver,
        )?))
    }

    fn columns(&self) -> &'static [&'static str] {
        &crate::io::rundir::TERNARY_TIMESERIES_COLUMNS
    }

    fn measure(&self, phi: &[f64], step: u64, t: f64) -> Result<Measured> {
        check_simplex(phi).map_err(|cause| Error::Numerical { step, t, cause })?;
        let n = self.len();
        let mut lphi = vec![0.0; phi.len()];
        let range = |f: &dyn Fn(usize) -> f64| {
            (0..n).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), i| {
                (lo.min(f(i)), hi.max(f(i)))
            })
        };
        let p = range(&|i| phi[i]);
        let m = range(&|i| phi[n + i]);
        let s = range(&|i| 1.0 - phi[i] - phi[n + i]);
        let mass = |f: &[f64]| f.iter().zip(&self.volume).map(|(x, v)| x * v).sum::<f64>();
        Ok(Measured {
            energy: diagnostics::ternary_energy(self, phi, &mut lphi),
            columns: vec![mass(&phi[..n]), mass(&phi[n..]), p.0, p.1, m.0, m.1, s.0],
            range: p,
            range_of: "phi_p",
        })
    }

    fn snapshot(&self, phi: &[f64]) -> Vec<(&'static str, Vec<f64>)> {
        let n = self.len();
        let (mut lphi, mut mu) = (vec![0.0; phi.len()], vec![0.0; phi.len()]);
        diagnostics::ternary_potentials(self, phi, &mut lphi, &mut mu);
        let solvent: Vec<f64> = (0..n).map(|i| 1.0 - phi[i] - phi[n + i]).collect();
        vec![
            ("phi_p", phi[..n].to_vec()),
            ("phi_s", solvent),
            ("phi_n", phi[n..].to_vec()),
            ("mu_p", mu[..n].to_vec()),
            ("mu_n", mu[n..].to_vec()),
        ]
    }
}

/// The text of DIR/config.toml: the resolved scene, headed by a comment that says what
/// `time.scheme = "auto"` picked (the scheme stays "auto", so a rerun picks again, the same).
fn config_text(cfg: &SceneConfig) -> Result<String> {
    let mut text = String::new();
    if let Some((_, note)) = auto::for_scene(cfg) {
        text.push_str(&format!("# {note}\n"));
    }
    text.push_str(&cfg.to_toml()?);
    Ok(text)
}

/// Run a scene to its end. Bad input is refused before anything is written.
pub fn run(cfg: SceneConfig, opts: &RunOptions, monitor: &mut dyn Monitor) -> Result<RunSummary> {
    let wall = Instant::now();
    if cfg.model.is_ternary() {
        let scene = TernaryScene::build(cfg)?;
        let phi = scene.initial_field()?;
        return run_model(&scene, phi, opts, monitor, wall);
    }
    let scene = Scene::build(cfg)?;
    let c = scene.initial_field()?;
    if let (Scheme::Explicit(e), false) = (&scene.config.time.scheme, opts.force) {
        let limit = stability::explicit_limit(&scene);
        let dt = e.dt;
        if dt > limit {
            return Err(bad_input!(
                "key `time.dt` = {dt}: above the explicit stability limit {} (from the operator's extreme eigenvalue and the largest f0''); lower it, use scheme = \"semi_implicit\", or pass --force",
                crate::numbers::sig(limit)
            ));
        }
    }
    run_model(&scene, c, opts, monitor, wall)
}

fn run_model(
    scene: &dyn Model,
    mut c: Vec<f64>,
    opts: &RunOptions,
    monitor: &mut dyn Monitor,
    wall: Instant,
) -> Result<RunSummary> {
    let cfg = &scene.particles().config;
    let mut stepper = scene.stepper(&c)?;
    let dir = choose_dir(cfg, opts)?;
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    for stale in ["error.txt", checkpoint::FILE] {
        let _ = std::fs::remove_file(dir.join(stale));
    }
    write_atomic(&dir.join("config.toml"), config_text(cfg)?.as_bytes())?;
    let columns = scene.columns();
    let start = Start {
        csv: CsvWriter::create(&dir.join("timeseries.csv"), columns)?,
        pvd: PvdCollection::new(pvd_path(&dir, cfg)),
        counters: Counters::default(),
        wall_offset: 0.0,
        resumed: false,
        columns: columns.len(),
    };
    monitor.start(&stepper.describe(), cfg.time.t_end);
    let result = advance(scene, &mut *stepper, &mut c, &dir, monitor, wall, start);
    record_failure(&dir, &result)?;
    result
}

/// What a run reports as it goes. The command line draws it (progress bar or log lines);
/// studies and tests pass `Silent`.
pub trait Monitor {
    /// Before the first step: what runs (scheme, solver), and to which time.
    fn start(&mut self, _what: &str, _t_end: f64) {}
    /// After every accepted step.
    fn step(&mut self, _t: f64, _dt: f64, _steps: u64, _rejected: u64) {}
}

/// A monitor that reports nothing.
pub struct Silent;

impl Monitor for Silent {}

/// Options of `sphch resume`.
#[derive(Clone, Debug, Default)]
pub struct ResumeOptions {
    /// A new end time: rewrites `time.t_end` in DIR/config.toml; the output schedule keeps its
    /// intervals and extends to the new end.
    pub t_end: Option<f64>,
}

/// Continue the run in `dir` from its checkpoint, with `dir/config.toml`. Rows and snapshots
/// written after the checkpoint are dropped first (they are re-reached identically), so the time
/// series and the .pvd hold every time once. Every check comes before the first write.
pub fn resume(dir: &Path, opts: &ResumeOptions, monitor: &mut dyn Monitor) -> Result<RunSummary> {
    let wall = Instant::now();
    let rundir = RunDir::open(dir)?;
    let mut cfg = rundir.config().clone();
    let ck = checkpoint::read(dir)?;
    let rewrite_config = match opts.t_end {
        Some(t) => {
            if !(t.is_finite() && t > ck.t) {
                return Err(bad_input!(
                    "--t-end {t}: must be a finite time after the checkpoint's t = {}",
                    ck.t
                ));
            }
            cfg.time.t_end = t;
            cfg = config::parse(&cfg.to_toml()?, "config.toml with --t-end", &[])?;
            true
        }
        None => false,
    };
    let t_end = cfg.time.t_end;
    if ck.t >= t_end - eps(t_end) {
        return Err(bad_input!(
            "{}: the run already reached t_end = {t_end}; pass --t-end T to continue it to T",
            dir.display()
        ));
    }
    let resumed = Resumed {
        dir,
        rundir: &rundir,
        ck: &ck,
        rewrite_config,
        wall,
    };
    if cfg.model.is_ternary() {
        resume_model(&TernaryScene::build(cfg)?, 2, resumed, monitor)
    } else {
        resume_model(&Scene::build(cfg)?, 1, resumed, monitor)
    }
}

/// What `resume` checked before the scene was built.
struct Resumed<'r> {
    dir: &'r Path,
    rundir: &'r RunDir,
    ck: &'r Checkpoint,
    rewrite_config: bool,
    wall: Instant,
}

/// `resume` with the scene built: `fields` values per particle.
fn resume_model(
    scene: &dyn Model,
    fields: usize,
    r: Resumed,
    monitor: &mut dyn Monitor,
) -> Result<RunSummary> {
    let Resumed {
        dir,
        rundir,
        ck,
        rewrite_config,
        wall,
    } = r;
    let config_path = rundir.config_path();
    let cfg = &scene.particles().config;
    if ck.c.len() != fields * scene.particles().len() {
        return Err(bad_input!(
            "{}: the checkpoint holds {} values, config.toml's scene {} particles × {fields} fields",
            checkpoint::path(dir).display(),
            ck.c.len(),
            scene.particles().len()
        ));
    }
    let mut c = ck.c.clone();
    let mut stepper = scene.stepper(&c)?;
    stepper
        .restore_state(&ck.stepper, &c)
        .map_err(|e| bad_input!("{}: {e}", checkpoint::path(dir).display()))?;
    if stepper.time() != ck.t || stepper.steps() != ck.steps {
        return Err(bad_input!(
            "{}: the checkpoint is at t = {}, step {}, but config.toml puts that step at t = {} (was time.dt changed?)",
            checkpoint::path(dir).display(),
            ck.t,
            ck.steps,
            stepper.time()
        ));
    }
    let pvd_file = rundir.pvd_path();
    let mut pvd = if ck.snapshots == 0 && !pvd_file.exists() {
        PvdCollection::new(pvd_file)
    } else {
        rundir.collection()?.clone()
    };
    if pvd.entries().len() < ck.snapshots as usize {
        return Err(bad_input!(
            "{}: lists {} snapshots, the checkpoint {}; the directory was changed after the run",
            pvd.path().display(),
            pvd.entries().len(),
            ck.snapshots
        ));
    }
    // A run written before the `newton_iterations` column continues with its own columns.
    let columns = rundir.check_timeseries_rows(ck.rows as usize)?;
    // The writes: the time series first.
    let csv_path = rundir.timeseries_path();
    truncate_csv_rows(&csv_path, ck.rows as usize)
        .map_err(|e| bad_input!("{e}; the time series does not match the checkpoint"))?;
    pvd.truncate(ck.snapshots as usize)?;
    if rewrite_config {
        write_atomic(&config_path, config_text(cfg)?.as_bytes())?;
    }
    let _ = std::fs::remove_file(dir.join("error.txt"));
    let start = Start {
        csv: CsvWriter::append(&csv_path, &scene.columns()[..columns])?,
        pvd,
        counters: Counters {
            rejected: ck.rejected,
            iterations: ck.iterations,
            newton: ck.newton,
            last_dt: ck.last_dt,
            rows: ck.rows,
            stalled: 0,
        },
        wall_offset: ck.wall_s,
        resumed: true,
        columns,
    };
    monitor.start(
        &format!(
            "resuming {} at t = {}, step {}, {}",
            dir.display(),
            ck.t,
            ck.steps,
            stepper.describe()
        ),
        cfg.time.t_end,
    );
    let result = advance(scene, &mut *stepper, &mut c, dir, monitor, wall, start);
    record_failure(dir, &result)?;
    result
}

fn pvd_path(dir: &Path, cfg: &SceneConfig) -> PathBuf {
    dir.join(format!("{}.pvd", cfg.name))
}

/// After a numerical failure, `DIR/error.txt` says where and why, and what to try.
fn record_failure(dir: &Path, result: &Result<RunSummary>) -> Result<()> {
    if let Err(e @ Error::Numerical { .. }) = result {
        let text = format!(
            "{e}\n\nThe time series holds every row up to the last good output time and the last snapshot is good.\n\
             Suggestion: a smaller time.dt (explicit), a tighter time.tol or larger time.stabilization (semi-implicit),\n\
             time.scheme = \"convex_splitting\" or \"auto\" for a deep quench of a logarithmic free energy,\n\
             or check the scene with `sphch check`.\n"
        );
        write_atomic(&dir.join("error.txt"), text.as_bytes())?;
    }
    Ok(())
}

/// Tolerance for "at an output time", as the schedule's stepping loop uses it.
fn eps(t: f64) -> f64 {
    1e-9 * t.max(1.0)
}

/// The driver's running totals, as they go into the CSV and the checkpoint.
#[derive(Clone, Copy, Debug, Default)]
struct Counters {
    rejected: u64,
    iterations: u64,
    newton: u64,
    last_dt: f64,
    /// Data rows written to timeseries.csv.
    rows: u64,
    /// Stagnated solves in this process (reported at the end, not checkpointed).
    stalled: u64,
}

/// Where `advance` starts: the outputs opened for writing and what a checkpoint carried over.
struct Start {
    csv: CsvWriter,
    pvd: PvdCollection,
    counters: Counters,
    /// Wall time of the earlier segments of this run.
    wall_offset: f64,
    /// Skip the output times the checkpoint is past, and the checkpoint at the start.
    resumed: bool,
    /// How many of `COLUMNS` the time series has (fewer for a run from an older build).
    columns: usize,
}

fn save_checkpoint(
    dir: &Path,
    stepper: &dyn TimeStepper,
    c: &[f64],
    n: &Counters,
    wall_s: f64,
    snapshots: usize,
) -> Result<()> {
    checkpoint::write(
        dir,
        &Checkpoint {
            t: stepper.time(),
            steps: stepper.steps(),
            rejected: n.rejected,
            iterations: n.iterations,
            newton: n.newton,
            last_dt: n.last_dt,
            wall_s,
            rows: n.rows,
            snapshots: snapshots as u64,
            c: c.to_vec(),
            stepper: stepper.save_state(),
        },
    )
}

/// Step through the output schedule from the stepper's time. Checkpoints go at output times
/// (after their row and snapshot), so writing them never changes the steps taken.
fn advance(
    scene: &dyn Model,
    stepper: &mut dyn TimeStepper,
    c: &mut [f64],
    dir: &Path,
    monitor: &mut dyn Monitor,
    wall: Instant,
    start: Start,
) -> Result<RunSummary> {
    let cfg = &scene.particles().config;
    let Start {
        mut csv,
        mut pvd,
        counters: mut k,
        wall_offset,
        resumed,
        columns,
    } = start;
    let wall_s = || wall_offset + wall.elapsed().as_secs_f64();
    let schedule = output_schedule(cfg);
    let t_end = cfg.time.t_end;
    let t0 = stepper.time();
    // An event is done once the stepper reached it (the loop condition below).
    let first = if resumed {
        schedule
            .iter()
            .position(|e| t0 < e.0 - eps(e.0))
            .unwrap_or(schedule.len())
    } else {
        0
    };
    let ck_every = cfg.output.checkpoint_every;
    let mut next_ck = if resumed {
        ((t0 / ck_every).floor() + 1.0) * ck_every
    } else {
        0.0
    };
    let mut summary = RunSummary {
        dir: dir.to_path_buf(),
        steps: stepper.steps(),
        rejected: k.rejected,
        t: t0,
        wall_s: wall_offset,
        energy: f64::NAN,
        c_min: 0.0,
        c_max: 0.0,
        range_of: "c",
        stalled_solves: 0,
    };
    for (i, &(t_out, row, snapshot)) in schedule.iter().enumerate().skip(first) {
        let eps = eps(t_out);
        while stepper.time() < t_out - eps {
            if let Some(signal) = interrupt::pending() {
                // The state is that of the last accepted step; every row so far is complete.
                csv.sync()?;
                save_checkpoint(dir, stepper, c, &k, wall_s(), pvd.entries().len())?;
                return Err(Error::Interrupted {
                    signal,
                    step: stepper.steps(),
                    t: stepper.time(),
                    dir: dir.to_path_buf(),
                });
            }
            let r = stepper.step(c, t_out)?;
            k.rejected += r.rejected;
            k.iterations += r.solver_iterations;
            k.newton += r.newton_iterations;
            k.stalled += r.stalled_solves;
            k.last_dt = r.dt;
            monitor.step(stepper.time(), r.dt, stepper.steps(), k.rejected);
        }
        let t = if t_out == t_end || (stepper.time() - t_out).abs() <= eps {
            t_out
        } else {
            stepper.time()
        };
        let m = scene.measure(c, stepper.steps(), t)?;
        if !m.energy.is_finite() {
            return Err(Error::Numerical {
                step: stepper.steps(),
                t,
                cause: format!("the free energy is {}", m.energy),
            });
        }
        summary = RunSummary {
            dir: dir.to_path_buf(),
            steps: stepper.steps(),
            rejected: k.rejected,
            t,
            wall_s: wall_s(),
            energy: m.energy,
            c_min: m.range.0,
            c_max: m.range.1,
            range_of: m.range_of,
            stalled_solves: k.stalled,
        };
        if row {
            let mut values = vec![stepper.steps() as f64, t, k.last_dt, m.energy];
            values.extend(&m.columns);
            values.extend([
                summary.wall_s,
                k.rejected as f64,
                k.iterations as f64,
                k.newton as f64,
            ]);
            csv.row(&values[..columns])?;
            k.rows += 1;
        }
        if snapshot {
            let file = write_snapshot(scene, c, dir, pvd.entries().len())?;
            pvd.add(t, &file)?;
        }
        if t >= next_ck - eps || i + 1 == schedule.len() {
            // The rows the checkpoint counts are on disk before it is.
            csv.sync()?;
            save_checkpoint(dir, stepper, c, &k, wall_s(), pvd.entries().len())?;
            next_ck = ((t / ck_every).floor() + 1.0) * ck_every;
        }
    }
    Ok(summary)
}

/// Snapshot `k`, returning the file the `.pvd` lists. A lattice scene's snapshot is the
/// lattice's grid, which ParaView's Contour, Slice and Clip filters work on (they find nothing
/// on vertex cells). Any other scene's is its particles (`.vtp`: the fields, volume, velocity and
/// id), with the fields interpolated onto the box's grid beside it (the `.vti` of the same name,
/// which the analyses read).
fn write_snapshot(scene: &dyn Model, c: &[f64], dir: &Path, k: usize) -> Result<String> {
    let p = scene.particles();
    let name = &p.config.name;
    let data = scene.snapshot(c);
    let fields: Vec<(&str, &[f64])> = data.iter().map(|(k, v)| (*k, &v[..])).collect();
    let grid = ImageGrid::lattice(&p.lattice.counts, p.lattice.spacing);
    if p.on_lattice() {
        let file = format!("{name}_{k:06}.vti");
        write_vti(&dir.join(&file), &grid, &fields)?;
        return Ok(file);
    }
    let values: Vec<&[f64]> = fields.iter().map(|f| f.1).collect();
    let image = p.image(&values, &grid);
    let mut gridded: Vec<(&str, &[f64])> = fields
        .iter()
        .zip(&image.fields)
        .map(|((name, _), v)| (*name, &v[..]))
        .collect();
    gridded.push(("inside", &image.inside));
    write_vti(&dir.join(format!("{name}_{k:06}.vti")), &grid, &gridded)?;
    let mut scalars = fields;
    scalars.push(("volume", &p.volume));
    let velocity = vec![[0.0; 3]; p.len()];
    let ids: Vec<u64> = (0..p.len() as u64).collect();
    let file = format!("{name}_{k:06}.vtp");
    write_particles_vtp(
        &dir.join(&file),
        &p.positions,
        &scalars,
        &[("velocity", &velocity)],
        &ids,
    )?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A snapshot time within the output resolution of t_end does not move the end of the run.
    #[test]
    fn the_schedule_ends_at_t_end() {
        let cfg = config::parse(
            config::VALIDATION_SCENE,
            "v",
            &["output.vtk_times=[0.0, 29999.99999999]".into()],
        )
        .unwrap();
        let s = output_schedule(&cfg);
        assert_eq!(s.last().map(|e| e.0), Some(30000.0));
        assert!(s.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(s.last().is_some_and(|e| e.1 && e.2));
    }
}
