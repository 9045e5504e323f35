//! The run's progress on the terminal: a bar when stderr is a terminal, a log line every ten
//! seconds otherwise, nothing with --quiet.

use sphch::numbers::sig;
use sphch::run::{Monitor, RunSummary};
use std::io::IsTerminal;
use std::time::Instant;

pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    plain: bool,
    quiet: bool,
    start: Instant,
    last_log: f64,
    t_end: f64,
}

impl Progress {
    pub fn new(quiet: bool) -> Progress {
        let terminal = std::io::stderr().is_terminal();
        Progress {
            bar: None,
            plain: !quiet && !terminal,
            quiet,
            start: Instant::now(),
            last_log: 0.0,
            t_end: f64::NAN,
        }
    }

    /// The closing line of a finished run.
    pub fn finish(&mut self, s: &RunSummary) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        if !self.quiet {
            eprintln!(
                "sphch: done, t = {} in {} steps ({} rejected), {:.2} s; E = {}, c in [{}, {}]; output in {}",
                s.t,
                s.steps,
                s.rejected,
                s.wall_s,
                sig(s.energy),
                sig(s.c_min),
                sig(s.c_max),
                s.dir.display()
            );
            if s.stalled_solves > 0 {
                eprintln!(
                    "sphch: note: {} nonlinear solves stopped at round-off stagnation (their last update within the square root of solver.newton_tol) instead of meeting solver.newton_tol",
                    s.stalled_solves
                );
            }
        }
    }
}

impl Monitor for Progress {
    fn start(&mut self, what: &str, t_end: f64) {
        self.t_end = t_end;
        if self.quiet {
            return;
        }
        eprintln!("sphch: {what}, to t = {t_end}");
        if !self.plain {
            let b = indicatif::ProgressBar::new(1000);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{bar:30} {percent:>3}% {msg} [{elapsed_precise}, ~{eta} left]",
            ) {
                b.set_style(style);
            }
            self.bar = Some(b);
        }
    }

    fn step(&mut self, t: f64, dt: f64, steps: u64, rejected: u64) {
        if let Some(b) = &self.bar {
            if steps.is_multiple_of(64) || t >= self.t_end {
                b.set_position((1000.0 * t / self.t_end) as u64);
                b.set_message(format!(
                    "t = {t:.4e}  dt = {dt:.3e}  steps {steps}  rejected {rejected}"
                ));
            }
        } else if self.plain && steps.is_multiple_of(256) {
            let w = self.start.elapsed().as_secs_f64();
            if w - self.last_log >= 10.0 {
                self.last_log = w;
                let left = if t > 0.0 {
                    w * (self.t_end - t) / t
                } else {
                    f64::NAN
                };
                eprintln!(
                    "sphch: t = {t:.4e} of {}, dt = {dt:.3e}, steps {steps}, rejected {rejected}, ~{left:.0} s left",
                    self.t_end
                );
            }
        }
    }
}

/// A bar left standing (interruption, failure) is removed before the message that follows.
impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}
