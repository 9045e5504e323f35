//! The `sphch` command line: parses arguments, calls the library, maps errors to exit codes.

mod cli;

use clap::{Parser, Subcommand};
use cli::progress::Progress;
use sphch::{commands, config, run};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sphch",
    version,
    about = "Cahn–Hilliard phase decomposition on SPH particles"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene (default: the paper's validation scene, embedded).
    Run {
        /// Scene file (TOML).
        config: Option<PathBuf>,
        /// Output directory (default runs/<name>/, a fresh name if that holds a run).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a key, e.g. --set domain.particles=[50,50] (VALUE is TOML; a bare word is a string).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Overwrite a directory that holds a run; allow an explicit dt above the stability limit.
        #[arg(long)]
        force: bool,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Continue a run from its last checkpoint (DIR/checkpoint.bin) with DIR/config.toml.
    Resume {
        /// The run directory.
        dir: PathBuf,
        /// A new end time (rewrites time.t_end in DIR/config.toml; the output schedule extends).
        #[arg(long = "t-end", value_name = "T")]
        t_end: Option<f64>,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Report what a scene needs and whether it is well posed, without running it.
    Check {
        config: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// The ternary phase diagram of a scene (model.free_energy = "flory_huggins_ternary"):
    /// DIR/binodal.csv (tie-line ends), DIR/spinodal.csv and DIR/phase-diagram.png.
    PhaseDiagram {
        config: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Work-precision study on the validation scene: error against wall time for every scheme.
    Accuracy {
        /// Where accuracy.csv goes.
        #[arg(long, default_value = "results/accuracy")]
        out: PathBuf,
        /// Only T = 50 and fewer runs.
        #[arg(long)]
        quick: bool,
        /// Only the default kernel (support 3.1).
        #[arg(long)]
        default_kernel_only: bool,
    },
    /// Difference between two runs of one scene at their common snapshot times (e.g. adaptive against explicit).
    Compare { run: PathBuf, reference: PathBuf },
    /// PNG figures from a run directory (concentration series, interface length) or a study (accuracy).
    Figures { dir: PathBuf },
    /// Coarsening law of a run: interface size by Canny edges, contour and structure factor per
    /// snapshot, power-law fit; writes DIR/coarsening.{csv,json,png}.
    Analyze { dir: PathBuf },
    /// Time the kernels side by side and print a Markdown report.
    Bench {
        /// Fewer repetitions and no 10⁶-particle case.
        #[arg(long)]
        quick: bool,
        /// Only the 3D section (32³, 64³ and 128³; 16³ and 32³ with --quick).
        #[arg(long = "3d")]
        three_d: bool,
    },
}

/// The end of a run: the closing line, or with --quiet only the directory (for scripts).
fn finished(progress: &mut Progress, s: &run::RunSummary, quiet: bool) {
    progress.finish(s);
    if quiet {
        println!("{}", s.dir.display());
    }
}

/// A scene with its overrides, refused if it cannot fit in memory; the notes its reading left go
/// to stderr, and what `time.scheme = "auto"` picks; with `warn`, its warnings too (`check`
/// prints them itself).
fn load(
    path: Option<&Path>,
    set: &[String],
    warn: bool,
) -> Result<config::SceneConfig, sphch::error::Error> {
    let loaded = config::load(path, set)?;
    sphch::memory::check(&loaded.scene)?;
    for note in &loaded.notes {
        eprintln!("sphch: note: {note}");
    }
    if let Some((_, note)) = sphch::integrate::auto::for_scene(&loaded.scene) {
        eprintln!("sphch: note: {note}");
    }
    if warn {
        for w in loaded.scene.warnings() {
            eprintln!("sphch: warning: {w}");
        }
    }
    Ok(loaded.scene)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if matches!(cli.command, Command::Run { .. } | Command::Resume { .. }) {
        if let Err(e) = sphch::interrupt::install() {
            eprintln!("sphch: warning: cannot handle SIGINT/SIGTERM ({e}); an interrupted run will not write a checkpoint");
        }
    }
    // On a worker of rayon's pool, so that the parallel loops of a step start from inside it
    // (a loop started from outside the pool hands its work over and waits to be woken).
    let result = rayon::scope(move |_| {
        match cli.command {
        Command::Run {
            config,
            out,
            set,
            force,
            quiet,
        } => {
            let mut progress = Progress::new(quiet);
            load(config.as_deref(), &set, true)
                .and_then(|cfg| run::run(cfg, &run::RunOptions { out, force }, &mut progress))
                .map(|s| finished(&mut progress, &s, quiet))
        }
        Command::Resume { dir, t_end, quiet } => {
            // The notes an old config.toml leaves (keys this version ignores) and what auto
            // picks; resume reports any error itself.
            let _ = load(Some(&dir.join("config.toml")), &[], true);
            let mut progress = Progress::new(quiet);
            run::resume(&dir, &run::ResumeOptions { t_end }, &mut progress)
                .map(|s| finished(&mut progress, &s, quiet))
        }
        Command::Check { config, set } => load(config.as_deref(), &set, false)
            .and_then(commands::check::check)
            .map(|r| print!("{r}")),
        Command::PhaseDiagram { config, out, set } => load(Some(&config), &set, false)
            .and_then(|cfg| commands::phase_diagram::phase_diagram(&cfg, &out))
            .map(|files| {
                for f in files {
                    println!("{}", f.display());
                }
            }),
        Command::Accuracy {
            out,
            quick,
            default_kernel_only,
        } => commands::accuracy::study(&out, quick, default_kernel_only, &mut |m| {
            eprintln!("accuracy: {m}")
        })
        .map(|entries| {
            for e in entries {
                println!(
                    "{:<16} {:<26} {:>8} order {} errors {:?} (extrapolated reference {:?}) F {:.2e} wall {:.3} s CPU {:.3} s steps {}",
                    e.kernel,
                    e.method,
                    e.parameter,
                    e.order,
                    e.errors,
                    e.extrapolated_errors,
                    e.energy_error,
                    e.wall_s,
                    e.cpu_s,
                    e.steps
                );
            }
        }),
        Command::Compare { run, reference } => {
            commands::compare::compare(&run, &reference).map(|(_, report)| print!("{report}"))
        }
        Command::Figures { dir } => commands::figures::figures(&dir).map(|files| {
            for f in files {
                println!("{}", f.display());
            }
        }),
        Command::Analyze { dir } => commands::analyze::analyze_run(&dir).map(|outcome| match outcome {
            commands::analyze::Outcome::Coarsening(a) => {
                let f = &a.fit;
                println!(
                    "exponent {:.4} (95 % CI {:.4} .. {:.4}) over t = {} .. {} ({:.2} decades, {} snapshots)",
                    f.omega.exponent, f.omega.ci95.0, f.omega.ci95.1, f.t_min, f.t_max, f.decades, f.omega.n
                );
                for p in a.files {
                    println!("{}", p.display());
                }
            }
            commands::analyze::Outcome::Membrane(m) => {
                print!("{}", commands::membrane::summary(&m));
                for p in m.files {
                    println!("{}", p.display());
                }
            }
            commands::analyze::Outcome::Fibre(f) => {
                print!("{}", commands::hollow_fibre::summary(&f));
                for p in f.files {
                    println!("{}", p.display());
                }
            }
        }),
        Command::Bench { quick, three_d } => {
            commands::bench::run(quick, three_d).map(|r| print!("{r}"))
        }
    }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ sphch::error::Error::Interrupted { .. }) => {
            eprintln!("sphch: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
        Err(e) => {
            eprintln!("sphch: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
