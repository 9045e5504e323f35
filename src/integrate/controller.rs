//! Adaptive step control for the implicit schemes, and the step loop (`StepClock::step`) that
//! every implicit stepper runs around its own attempts (`Attempt`).
//!
//! The error that matters is the error of the pattern, not of c itself: the initial noise is
//! 5e-4, so an absolute test would step straight over the linear instability.
//!
//! The estimate is step doubling (see `semi_implicit`): the same scheme takes one step of Δt
//! (`c1`) and two of Δt/2 (`c2`), and the Richardson estimate of the error of `c2` is
//! ‖c1 − c2‖/(2^p − 1) for a scheme of order p (p = 2 for SBDF2 once it has a history, 1 for
//! order 1 and for SBDF2's first, backward-Euler step); that local error scales as Δt^(p+1). The
//! estimate is divided by the size of the pattern of `c2`, ‖c2 − ⟨c2⟩‖, both as RMS over
//! particles, and compared with `time.tol`. An accepted step keeps `c2` (not the extrapolation).
//!
//! Steps are kept on a ladder of values 2^(k/8) so that a direct solver can reuse cached
//! factorisations; the step ratio is limited to 2 (variable-step BDF2 is zero-stable below 1+√2).

use super::newton::SolveCost;
use super::{ConvexSplittingState, StepFailure, StepReport};
use crate::config::StepControl;
use crate::error::{Error, Result};

pub struct Controller {
    tol: f64,
    dt_min: f64,
    dt_max: f64,
    /// The step the controller wants next (before landing on an output time).
    dt_next: f64,
    last_reason: String,
    /// Fields in the vectors it judges, one after the other.
    fields: usize,
}

/// What the controller carries from one step to the next (its limits come from the scene).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    pub dt_next: f64,
    pub last_reason: String,
}

const SAFETY: f64 = 0.9;
const MAX_GROWTH: f64 = 2.0;
const MAX_SHRINK: f64 = 0.2;
/// RMS deviation (in c) below which a field counts as uniform; far below any noise amplitude used.
const PATTERN_FLOOR: f64 = 1e-9;
/// Steps per factor of two on the ladder.
const LADDER: f64 = 8.0;

impl Controller {
    pub fn new(tol: f64, dt_min: f64, dt_max: f64, dt_initial: f64) -> Self {
        Controller {
            tol,
            dt_min,
            dt_max,
            dt_next: dt_initial.clamp(dt_min, dt_max),
            last_reason: String::new(),
            fields: 1,
        }
    }

    /// For vectors of `fields` fields one after the other (the ternary model's two).
    pub fn with_fields(self, fields: usize) -> Self {
        Controller {
            fields: fields.max(1),
            ..self
        }
    }

    pub fn tol(&self) -> f64 {
        self.tol
    }

    pub fn dt_min(&self) -> f64 {
        self.dt_min
    }

    pub(crate) fn last_reason(&self) -> &str {
        &self.last_reason
    }

    pub fn save_state(&self) -> ControllerState {
        ControllerState {
            dt_next: self.dt_next,
            last_reason: self.last_reason.clone(),
        }
    }

    pub fn restore_state(&mut self, s: &ControllerState) {
        self.dt_next = s.dt_next;
        self.last_reason.clone_from(&s.last_reason);
    }

    fn ladder(dt: f64) -> f64 {
        2f64.powf((dt.log2() * LADDER).floor() / LADDER)
    }

    /// The step to try, given the time left to the next output: land on it exactly, and avoid
    /// a sliver of a step just before it.
    /// `prev_dt` is the last accepted step: the ratio to it stays below `MAX_GROWTH`, also after
    /// a short step that landed on an output time.
    pub(crate) fn propose(&mut self, remaining: f64, prev_dt: Option<f64>) -> f64 {
        let dt = prev_dt.map_or(self.dt_next, |p| self.dt_next.min(MAX_GROWTH * p));
        if remaining <= dt {
            remaining
        } else if remaining < 1.5 * dt {
            0.5 * remaining
        } else {
            dt
        }
    }

    /// Error `scale·‖c1 − c2‖` relative to the pattern of `c2`, for an estimate that scales as
    /// Δt^`power`; accepts or rejects the step and sets the next proposal either way.
    pub(crate) fn accept(
        &mut self,
        c1: &[f64],
        c2: &[f64],
        scale: f64,
        power: f64,
        dt: f64,
    ) -> bool {
        let n = c2.len() as f64;
        // The pattern of each field about its own mean (two fields: φ_P and φ_N one after the
        // other, whose means differ by far more than their patterns).
        let block = c2.len() / self.fields;
        let (mut e2, mut p2) = (0.0, 0.0);
        for (f1, f2) in c1.chunks(block).zip(c2.chunks(block)) {
            let mean = f2.iter().sum::<f64>() / f2.len() as f64;
            for (a, b) in f1.iter().zip(f2) {
                e2 += (a - b) * (a - b);
                p2 += (b - mean) * (b - mean);
            }
        }
        // A (nearly) uniform field has no pattern to be relative to: below an RMS of
        // PATTERN_FLOOR the error is measured in units of the floor.
        let p2 = p2.max(n * PATTERN_FLOOR * PATTERN_FLOOR);
        let err = scale * (e2 / p2).sqrt() / self.tol;
        let factor = if err > 0.0 {
            SAFETY * err.powf(-1.0 / power)
        } else {
            MAX_GROWTH
        };
        let ok = err <= 1.0;
        let grow = if ok {
            factor.min(MAX_GROWTH)
        } else {
            factor.clamp(MAX_SHRINK, 0.9)
        };
        // Only a full step says how large the next one may be; a landing step may not shrink it.
        let base = if ok && dt < self.dt_next {
            self.dt_next.max(dt * grow)
        } else {
            dt * grow
        };
        self.dt_next = Self::ladder(base).clamp(self.dt_min, self.dt_max);
        if !ok {
            self.last_reason = format!(
                "relative local error {:.3e} above time.tol = {:.1e}",
                err * self.tol,
                self.tol
            );
        }
        ok
    }

    /// A step that failed outright (NaN, c outside (0,1), solver failure): retry at a quarter.
    pub(crate) fn reject_failure(&mut self, reason: String) {
        self.dt_next = Self::ladder(self.dt_next * 0.25);
        self.last_reason = reason;
    }
}

/// The time of a convex-splitting stepper (binary or ternary) and how its steps are chosen and
/// judged: the step loop both run, around their own attempts.
pub(crate) struct StepClock {
    pub t: f64,
    pub steps: u64,
    /// The step that reached the current state (`None` before the first), and the last accepted
    /// step (both half steps when adaptive).
    pub now_dt: Option<f64>,
    pub last_dt: Option<f64>,
    fixed_dt: f64,
    pub controller: Option<Controller>,
    order: u8,
}

impl StepClock {
    /// The clock of a stepper of `fields` fields.
    pub fn new(t: &StepControl, fields: usize) -> StepClock {
        StepClock {
            t: 0.0,
            steps: 0,
            now_dt: None,
            last_dt: None,
            fixed_dt: t.dt.unwrap_or(f64::NAN),
            controller: t.adaptive.then(|| {
                Controller::new(t.tol, t.dt_min, t.dt_max, t.first_step()).with_fields(fields)
            }),
            order: t.order,
        }
    }

    pub fn adaptive(&self) -> bool {
        self.controller.is_some()
    }

    /// The step to try towards `t_stop`: the controller's, or the fixed one; a failure once the
    /// adaptive step fell below `time.dt_min` after `rejected` rejections.
    pub fn propose(&mut self, t_stop: f64, rejected: u64) -> Result<f64> {
        let remaining = t_stop - self.t;
        let dt = match &mut self.controller {
            Some(ctl) => ctl.propose(remaining, self.last_dt),
            None => fixed_step(self.fixed_dt, remaining, self.order, self.last_dt),
        };
        if let Some(ctl) = &self.controller {
            if dt < ctl.dt_min() {
                return Err(self.fail(format!(
                    "the adaptive step fell to {dt:.3e}, below time.dt_min = {:.3e}, after {rejected} rejections; last cause: {}",
                    ctl.dt_min(),
                    ctl.last_reason()
                )));
            }
        }
        Ok(dt)
    }

    /// An attempt's outcome: its cost, or `None` for a failed solve that the adaptive step
    /// retries smaller; an error when a fixed step fails.
    pub fn settle<T>(
        &mut self,
        outcome: std::result::Result<T, StepFailure>,
        dt: f64,
    ) -> Result<Option<T>> {
        match (outcome, &mut self.controller) {
            (Ok(v), _) => Ok(Some(v)),
            (Err(e), Some(ctl)) => {
                ctl.reject_failure(e.to_string());
                Ok(None)
            }
            (Err(e), None) => Err(self.fail(format!("with fixed dt = {dt}: {e}"))),
        }
    }

    /// Whether a solved attempt is accepted: always at a fixed step; adaptive, when step
    /// doubling's error estimate from the single step `full` and the two half steps `double` is
    /// within tolerance.
    pub fn accept(&mut self, (full, double): (&[f64], &[f64]), dt: f64) -> bool {
        let Some(ctl) = &mut self.controller else {
            return true;
        };
        let p = if self.order == 2 && self.now_dt.is_some() {
            2
        } else {
            1
        };
        ctl.accept(
            full,
            double,
            1.0 / ((1 << p) - 1) as f64,
            (p + 1) as f64,
            dt,
        )
    }

    /// An accepted step of `dt` towards `t_stop` (adaptive: two half steps).
    pub fn advance(&mut self, dt: f64, t_stop: f64) {
        self.now_dt = Some(if self.adaptive() { 0.5 * dt } else { dt });
        self.last_dt = Some(dt);
        self.t = if (t_stop - (self.t + dt)).abs() <= 1e-12 * t_stop.abs().max(1.0) {
            t_stop
        } else {
            self.t + dt
        };
        self.steps += 1;
    }

    pub fn fail(&self, cause: String) -> Error {
        Error::Numerical {
            step: self.steps,
            t: self.t,
            cause,
        }
    }

    /// The clock as a checkpoint holds it (with the scheme's previous level).
    pub fn save(&self, prev_c: Vec<f64>, d: Vec<f64>) -> ConvexSplittingState {
        ConvexSplittingState {
            t: self.t,
            steps: self.steps,
            now_dt: self.now_dt,
            last_dt: self.last_dt,
            prev_c,
            d,
            controller: self.controller.as_ref().map(Controller::save_state),
        }
    }

    pub fn restore(&mut self, s: &ConvexSplittingState) -> Result<()> {
        self.restore_parts(s.t, s.steps, (s.now_dt, s.last_dt), &s.controller)
    }

    /// The clock as a checkpoint of any scheme holds it.
    pub fn restore_parts(
        &mut self,
        t: f64,
        steps: u64,
        (now_dt, last_dt): (Option<f64>, Option<f64>),
        controller: &Option<ControllerState>,
    ) -> Result<()> {
        restore_controller(&mut self.controller, controller)?;
        self.t = t;
        self.steps = steps;
        self.now_dt = now_dt;
        self.last_dt = last_dt;
        Ok(())
    }

    pub fn describe(&self) -> String {
        match &self.controller {
            Some(c) => format!("adaptive, tol = {}", c.tol()),
            None => format!("dt = {}", self.fixed_dt),
        }
    }
}

/// A stepper's attempts, as `StepClock::step` drives them.
pub(crate) trait Attempt {
    /// Solve a step of `dt` from `x` (adaptive: the step and its two halves) and check the
    /// result; a failure's cause (the step is then retried smaller, or the run fails).
    fn attempt(
        &mut self,
        x: &[f64],
        dt: f64,
        clock: &StepClock,
    ) -> std::result::Result<SolveCost, StepFailure>;
    /// Whether a solved attempt from `x` must be redone at the same step (it changed what the
    /// step depends on).
    fn redo(&mut self, _x: &[f64], _clock: &StepClock) -> bool {
        false
    }
    /// The single step's result and the two half steps' (step doubling's estimate).
    fn results(&self) -> (&[f64], &[f64]);
    /// Take the solved attempt: shift the history, write the new state into `x`.
    fn take(&mut self, x: &mut [f64], adaptive: bool);
}

impl StepClock {
    /// One accepted step towards `t_stop`: attempts until one is solved and, when adaptive,
    /// within tolerance.
    pub fn step(&mut self, a: &mut impl Attempt, x: &mut [f64], t_stop: f64) -> Result<StepReport> {
        let mut report = StepReport::default();
        loop {
            let dt = self.propose(t_stop, report.rejected)?;
            let outcome = a.attempt(x, dt, self);
            let Some(cost) = self.settle(outcome, dt)? else {
                report.rejected += 1;
                continue;
            };
            report.newton_iterations += cost.newton;
            report.solver_iterations += cost.krylov;
            report.stalled_solves += cost.stalled;
            if a.redo(x, self) || !self.accept(a.results(), dt) {
                report.rejected += 1;
                continue;
            }
            a.take(x, self.adaptive());
            self.advance(dt, t_stop);
            report.dt = dt;
            return Ok(report);
        }
    }
}

/// A fixed step towards an output `remaining` away: `dt`, cut to land on the output, and at
/// order 2 grown back from such a cut by at most `MAX_GROWTH` a step (relative to `last_dt`, the
/// last step taken): variable-step BDF2 is zero-stable only for ratios below 1 + √2, and an output
/// time that is not a multiple of `dt` leaves a sliver of a step before it.
pub(crate) fn fixed_step(dt: f64, remaining: f64, order: u8, last_dt: Option<f64>) -> f64 {
    let regrow = match (order, last_dt) {
        (2, Some(last)) => MAX_GROWTH * last,
        _ => f64::INFINITY,
    };
    dt.min(regrow).min(remaining)
}

/// A saved controller into the stepper's: both there or neither, else the checkpoint is of a run
/// with another `time.adaptive`.
pub(crate) fn restore_controller(
    ctl: &mut Option<Controller>,
    saved: &Option<ControllerState>,
) -> Result<()> {
    match (ctl, saved) {
        (Some(ctl), Some(cs)) => ctl.restore_state(cs),
        (None, None) => {}
        _ => {
            return Err(crate::bad_input!(
                "key `time.adaptive` differs from the run the checkpoint was written by"
            ))
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lands_on_output_times_and_limits_growth() {
        let mut c = Controller::new(1e-3, 1e-8, 100.0, 0.1);
        assert_eq!(c.propose(0.05, None), 0.05);
        assert_eq!(c.propose(0.12, None), 0.06);
        assert_eq!(
            c.propose(1.0, Some(0.01)),
            0.02,
            "ratio to the last step limited"
        );
        let a = vec![0.0, 1.0, 2.0];
        assert!(c.accept(&a, &a, 1.0, 2.0, 0.1));
        assert!(c.propose(1e9, None) <= 0.2 + 1e-12, "growth limited to 2");
        let b = vec![0.1, 1.0, 2.0];
        assert!(
            !c.accept(&b, &a, 1.0, 2.0, 0.2),
            "error far above tol is rejected"
        );
        assert!(c.propose(1e9, None) < 0.2);
    }

    #[test]
    fn ladder_values_are_reused() {
        let x = Controller::ladder(0.37);
        assert_eq!(Controller::ladder(x), x);
        assert!(x <= 0.37 && x > 0.37 / 2f64.powf(1.0 / 8.0));
    }
}
