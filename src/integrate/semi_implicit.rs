//! Linearly-stabilised semi-implicit schemes for `dc/dt = M L (f0'(c) − κ L c)`:
//! the stiff linear part `M S L c − M κ L² c` implicit, `M L (f0'(c) − S c)` explicit.
//!
//! - order 1: `(I − Δt M S L + Δt M κ L²) c¹ = cⁿ + Δt M L g(cⁿ)`, `g = f0' − S c`;
//! - order 2: variable-step SBDF2 with `ω = Δtₙ/Δtₙ₋₁`, `γ₀ = (1+2ω)/(1+ω)`:
//!   `γ₀ c² − (1+ω) cⁿ + ω²/(1+ω) cⁿ⁻¹ = Δt [M S L − M κ L²] c² + Δt M L [(1+ω) gⁿ − ω gⁿ⁻¹]`.
//!
//! A variable mobility M(c) (`L_M` of Eq. 17 in place of `M L`) keeps the constant-coefficient
//! implicit operator above with a reference mobility `M_ref = max M` over c ∈ [0, 1] (m0/4 for
//! the degenerate M = m0 c(1−c)) and moves the difference to the explicit side:
//! `dc/dt = M_ref L(S c − κ L c) + [L_{M(c)} μ(c) − M_ref L(S c − κ L c)]`, the bracket at cⁿ
//! (SBDF2 extrapolates it like g), so the solvers (FFT, Fourier-banded, direct) are unchanged.
//! Why it stays stable: for one Fourier mode (eigenvalue λ < 0 of L) with frozen coefficients,
//! first order amplifies by `ξ = 1 + Δt σ / (1 + Δt M_ref |λ|(S + κ|λ|))`, σ = `M λ(f0'' − κλ)`
//! the mode's true rate. A growing mode grows; a decaying one keeps `|ξ| ≤ 1` for every Δt when
//! `M (f0'' + κ|λ|) ≤ 2 M_ref (S + κ|λ|)`, which `M ≤ M_ref` with the usual `S ≥ ½ f0''` gives
//! (the grid-scale κ term alone asks `M ≤ 2 M_ref`). It assumes M varies slowly over the stencil;
//! it is not an energy-stability proof (`L_M` and `L` do not commute), and SBDF2 is not covered
//! by this one-step argument. The price is an error `Δt M_ref L(S − κL)(cⁿ⁺¹ − cⁿ)` like the
//! stabilisation's, larger where M ≪ M_ref, which the step-doubling control sees.
//!
//! Adaptive steps use step doubling: one step of Δt against two of Δt/2. An embedded estimate
//! (first- against second-order, or extrapolation of the history) cannot see the stabilisation's
//! own error — with S Δt |λ| ≫ 1 the scheme follows a smooth but slowed-down path that every
//! same-step comparison finds accurate — whereas that error depends on Δt, so doubling sees it.

use super::controller::{Attempt, StepClock};
use super::newton::SolveCost;
use super::{check_field, SemiImplicitState, StepFailure, StepReport, StepperState, TimeStepper};
use crate::config::{SemiImplicitConfig, SolverConfig};
use crate::error::Result;
use crate::linsolve::{self, LinearSolver, Multiplier};
use crate::model::PhaseDiagram;
use crate::operators::MobilityLaplacian;
use crate::scene::Scene;
use rayon::prelude::*;

/// A state a step starts from: c and L g(c).
struct Level {
    c: Vec<f64>,
    lg: Vec<f64>,
}

impl Level {
    fn new(n: usize) -> Level {
        Level {
            c: vec![0.0; n],
            lg: vec![0.0; n],
        }
    }
}

/// Scratch of the explicit part under a variable mobility: `L_M`, `L c`, μ and `L_M μ`.
struct Variable<'a> {
    op: MobilityLaplacian<'a>,
    lc: Vec<f64>,
    mu: Vec<f64>,
    lm: Vec<f64>,
}

pub struct SemiImplicit<'a> {
    clock: StepClock,
    levels: Levels<'a>,
}

/// The scheme's levels, solver and stabilisation: what an attempt uses besides the clock.
struct Levels<'a> {
    scene: &'a Scene,
    solver: Box<dyn LinearSolver + 'a>,
    order: u8,
    /// Linear stabilisation S, and the range of c it covers.
    stabilization: f64,
    s_range: (f64, f64),
    s_fixed: bool,
    /// The current state's L g (its c is the caller's).
    now_lg: Vec<f64>,
    /// The range of c the last solved attempt reached.
    range: (f64, f64),
    /// The state before, for SBDF2.
    prev: Level,
    // Scratch, allocated once: the full step, the half step, the two half steps.
    full: Vec<f64>,
    half: Level,
    double: Vec<f64>,
    g: Vec<f64>,
    rhs: Vec<f64>,
    variable: Option<Variable<'a>>,
}

impl<'a> SemiImplicit<'a> {
    pub fn new(
        scene: &'a Scene,
        params: &SemiImplicitConfig,
        solver: &SolverConfig,
        c0: &[f64],
    ) -> Result<Self> {
        let t = &params.step;
        let solver = linsolve::for_scene(scene, solver)?;
        let range = c0
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let (stabilization, s_range) = match params.stabilization {
            Some(s) => (s, range),
            None => phase_stabilization(scene, range),
        };
        refuse_frozen(scene, stabilization, params)?;
        let n = scene.len();
        Ok(SemiImplicit {
            clock: StepClock::new(t, 1),
            levels: Levels {
                scene,
                solver,
                order: t.order,
                stabilization,
                s_range,
                s_fixed: params.stabilization.is_some(),
                now_lg: vec![0.0; n],
                range,
                prev: Level::new(n),
                full: vec![0.0; n],
                half: Level::new(n),
                double: vec![0.0; n],
                g: vec![0.0; n],
                rhs: vec![0.0; n],
                variable: scene.mobility_operator().map(|op| Variable {
                    op,
                    lc: vec![0.0; n],
                    mu: vec![0.0; n],
                    lm: vec![0.0; n],
                }),
            },
        })
    }
}

impl Levels<'_> {
    /// One step of length `dt` from `c` (with `L g(c)` = `lg`, reached by a step `dt_c`) into `out`,
    /// SBDF2 when order 2 and a previous state exist, first order otherwise.
    #[allow(clippy::too_many_arguments)]
    fn single_step(
        solver: &mut dyn LinearSolver,
        scene: &Scene,
        order: u8,
        s: f64,
        rhs: &mut [f64],
        (c, lg, dt_c): (&[f64], &[f64], Option<f64>),
        prev: (&[f64], &[f64]),
        dt: f64,
        out: &mut [f64],
    ) -> std::result::Result<u64, linsolve::SolveError> {
        let m = scene.mobility;
        match dt_c.filter(|_| order == 2) {
            None => {
                let a = dt * m;
                for i in 0..c.len() {
                    rhs[i] = c[i] + a * lg[i];
                }
                solver.prepare(a * s, a * scene.kappa)?;
                out.copy_from_slice(c);
            }
            Some(dt_prev) => {
                let w = dt / dt_prev;
                let g0 = (1.0 + 2.0 * w) / (1.0 + w);
                // cn − cp = 1 exactly in floating point (cn ∈ [1, 2]): no mass drifts in through the weights.
                let cn = (1.0 + w) / g0;
                let cp = cn - 1.0;
                let a = dt * m / g0;
                let (pc, plg) = prev;
                for i in 0..c.len() {
                    rhs[i] = cn * c[i] - cp * pc[i] + a * ((1.0 + w) * lg[i] - w * plg[i]);
                    out[i] = c[i] + w * (c[i] - pc[i]);
                }
                solver.prepare(a * s, a * scene.kappa)?;
            }
        }
        let iterations = solver.solve(rhs, out)?.iterations;
        // The exact solution keeps Σ V c (the operator's V-weighted column sums vanish); remove
        // the solver's round-off from it, which would otherwise random-walk over 10⁴ steps.
        let v = &scene.volume;
        let missing = dot(v, c) - dot(v, out);
        let shift = missing / v.iter().sum::<f64>();
        out.iter_mut().for_each(|x| *x += shift);
        Ok(iterations)
    }

    /// `y = L x`. In 3D the stencil has 122 neighbours and an exact transform solver applies L
    /// for less (at 32³ an FFT solve takes 0.34 ms, the stencil product 1.7 ms: `sphch bench
    /// --3d`); in 2D the stencil is the cheaper one, and 2D results stay bitwise what they were.
    fn apply_laplacian(scene: &Scene, solver: &mut dyn LinearSolver, x: &[f64], y: &mut [f64]) {
        if scene.lattice.dim() == 3 && solver.apply_pair(x, (Multiplier::MinusLaplacian, y), None) {
            y.iter_mut().for_each(|v| *v = -*v);
        } else {
            scene.laplacian.apply(x, y);
        }
    }

    /// The explicit rate over the reference mobility, into `lg`: `L g(c)` with `g = f0'(c) − S c`
    /// for a constant M; `L_{M(c)} μ / M_ref − L(S c − κ L c)` for a variable one.
    fn explicit_part(
        scene: &Scene,
        solver: &mut dyn LinearSolver,
        s: f64,
        g: &mut [f64],
        c: &[f64],
        lg: &mut [f64],
        variable: &mut Option<Variable>,
    ) {
        let fe = &*scene.free_energy;
        let Some(v) = variable else {
            g.par_chunks_mut(4096)
                .zip(c.par_chunks(4096))
                .for_each(|(g, c)| {
                    for (g, &c) in g.iter_mut().zip(c) {
                        *g = fe.df(c) - s * c;
                    }
                });
            // L annihilates constants; removing the mean first keeps round-off from adding mass.
            let mean = g.iter().sum::<f64>() / g.len() as f64;
            g.iter_mut().for_each(|g| *g -= mean);
            Self::apply_laplacian(scene, solver, g, lg);
            return;
        };
        let kappa = scene.kappa;
        scene.laplacian.apply(c, &mut v.lc);
        g.par_chunks_mut(4096)
            .zip(v.mu.par_chunks_mut(4096))
            .zip(c.par_chunks(4096).zip(v.lc.par_chunks(4096)))
            .for_each(|((g, mu), (c, lc))| {
                for ((g, mu), (&c, &lc)) in g.iter_mut().zip(mu).zip(c.iter().zip(lc)) {
                    *mu = fe.df(c) - kappa * lc;
                    *g = s * c - kappa * lc;
                }
            });
        let mean = g.iter().sum::<f64>() / g.len() as f64;
        g.iter_mut().for_each(|g| *g -= mean);
        let law = scene.mobility_law;
        v.op.refresh(c, |c| law.at(c));
        v.op.apply(&v.mu, &mut v.lm);
        scene.laplacian.apply(g, lg);
        let r = 1.0 / scene.mobility;
        lg.par_chunks_mut(4096)
            .zip(v.lm.par_chunks(4096))
            .for_each(|(lg, lm)| {
                for (lg, &lm) in lg.iter_mut().zip(lm) {
                    *lg = r * lm - *lg;
                }
            });
    }

    /// Raise S when c reaches compositions where f0'' exceeds 2S (the energy-stability
    /// condition). Returns whether S changed, so the step that got there is redone.
    fn update_stabilization(&mut self, c: &[f64], range: (f64, f64), has_prev: bool) -> bool {
        if self.s_fixed || (range.0 >= self.s_range.0 && range.1 <= self.s_range.1) {
            return false;
        }
        let (s, r) = default_stabilization(
            self.scene,
            (range.0.min(self.s_range.0), range.1.max(self.s_range.1)),
        );
        self.s_range = r;
        if s > self.stabilization {
            self.set_stabilization(s, c, has_prev);
            return true;
        }
        false
    }

    /// S, and the history's explicit parts made consistent with it (the previous level's when
    /// `has_prev`).
    fn set_stabilization(&mut self, s: f64, c: &[f64], has_prev: bool) {
        self.stabilization = s;
        self.explicit_parts(c, has_prev);
    }

    /// L g of the current level `c` and, when `has_prev`, of the previous one, at today's S.
    fn explicit_parts(&mut self, c: &[f64], has_prev: bool) {
        let s = self.stabilization;
        Self::explicit_part(
            self.scene,
            &mut *self.solver,
            s,
            &mut self.g,
            c,
            &mut self.now_lg,
            &mut self.variable,
        );
        if has_prev {
            Self::explicit_part(
                self.scene,
                &mut *self.solver,
                s,
                &mut self.g,
                &self.prev.c,
                &mut self.prev.lg,
                &mut self.variable,
            );
        }
    }

    /// The step's result into `self.double` (adaptive: two half steps, with `self.full` the
    /// single step) or `self.full` (fixed step).
    fn solve(
        &mut self,
        c: &[f64],
        dt: f64,
        clock: &StepClock,
    ) -> std::result::Result<u64, linsolve::SolveError> {
        let (sc, order, s) = (self.scene, self.order, self.stabilization);
        let solver = &mut *self.solver;
        let now = (c, &self.now_lg[..], clock.now_dt);
        let prev = (&self.prev.c[..], &self.prev.lg[..]);
        let mut iters = Self::single_step(
            solver,
            sc,
            order,
            s,
            &mut self.rhs,
            now,
            prev,
            dt,
            &mut self.full,
        )?;
        if clock.adaptive() {
            iters += Self::single_step(
                solver,
                sc,
                order,
                s,
                &mut self.rhs,
                now,
                prev,
                0.5 * dt,
                &mut self.half.c,
            )?;
            Self::explicit_part(
                sc,
                solver,
                s,
                &mut self.g,
                &self.half.c,
                &mut self.half.lg,
                &mut self.variable,
            );
            let mid = (&self.half.c[..], &self.half.lg[..], Some(0.5 * dt));
            iters += Self::single_step(
                solver,
                sc,
                order,
                s,
                &mut self.rhs,
                mid,
                (c, &self.now_lg[..]),
                0.5 * dt,
                &mut self.double,
            )?;
        }
        Ok(iters)
    }
}

impl Attempt for Levels<'_> {
    fn attempt(
        &mut self,
        c: &[f64],
        dt: f64,
        clock: &StepClock,
    ) -> std::result::Result<SolveCost, StepFailure> {
        let iterations = self.solve(c, dt, clock).map_err(StepFailure::Linear)?;
        let result = if clock.adaptive() {
            &self.double
        } else {
            &self.full
        };
        let log = self.scene.free_energy.is_logarithmic();
        self.range = check_field(result, log, clock.steps + 1, clock.t + dt)?;
        Ok(SolveCost {
            krylov: iterations,
            ..SolveCost::default()
        })
    }

    /// The step reached compositions the old S did not cover: redo it with the new S.
    fn redo(&mut self, c: &[f64], clock: &StepClock) -> bool {
        self.update_stabilization(c, self.range, clock.now_dt.is_some())
    }

    fn results(&self) -> (&[f64], &[f64]) {
        (&self.full, &self.double)
    }

    /// Shift the history (adaptive steps end on the second half step), then the new level's
    /// explicit part and S for the range it reached.
    fn take(&mut self, c: &mut [f64], adaptive: bool) {
        if adaptive {
            std::mem::swap(&mut self.prev, &mut self.half);
            c.copy_from_slice(&self.double);
        } else {
            self.prev.c.copy_from_slice(c);
            std::mem::swap(&mut self.prev.lg, &mut self.now_lg);
            c.copy_from_slice(&self.full);
        }
        Self::explicit_part(
            self.scene,
            &mut *self.solver,
            self.stabilization,
            &mut self.g,
            c,
            &mut self.now_lg,
            &mut self.variable,
        );
        self.update_stabilization(c, self.range, true);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// `S = ½ max f0''` over the range c takes, with headroom so S is not raised every step.
/// Returns S and the range it covers. Starting from the range of the field (not the binodal)
/// keeps S, and the error it adds, small while the pattern is still forming.
pub(crate) fn default_stabilization(scene: &Scene, range: (f64, f64)) -> (f64, (f64, f64)) {
    let fe = &*scene.free_energy;
    let (lo, hi) = range;
    let width = (hi - lo).max(1e-3);
    let (mut lo, mut hi) = (lo - 0.25 * width, hi + 0.25 * width);
    if fe.is_logarithmic() {
        lo = lo.max(0.5 * range.0);
        hi = hi.min(1.0 - 0.5 * (1.0 - range.1));
    }
    let n = 400;
    let max = (0..=n)
        .map(|i| fe.d2f(lo + (hi - lo) * i as f64 / n as f64))
        .fold(0.0f64, f64::max);
    (0.5 * max, (lo, hi))
}

/// The default S: `½ max f0''` over the range c will take, the binodal compositions and, under a
/// log free energy, down to 0.4 of the binodal distance from 0 and 1, where interfaces overshoot:
/// too small an S makes the scheme nearly unstable and the controller crawls, too large adds
/// error (the measurement is in `results/stiff/README.md`, "The semi-implicit stabilisation").
pub(crate) fn phase_stabilization(scene: &Scene, range: (f64, f64)) -> (f64, (f64, f64)) {
    let fe = &*scene.free_energy;
    let (mut lo, mut hi) = range;
    if let Some(pd) = PhaseDiagram::of(fe) {
        let (b0, b1) = pd.binodal;
        if fe.is_logarithmic() {
            lo = lo.min(0.4 * b0);
            hi = hi.max(1.0 - 0.4 * (1.0 - b1));
        } else {
            lo = lo.min(b0 - 0.1 * (b1 - b0));
            hi = hi.max(b1 + 0.1 * (b1 - b0));
        }
    }
    let n = 400;
    let max = (0..=n)
        .map(|i| fe.d2f(lo + (hi - lo) * i as f64 / n as f64))
        .fold(0.0f64, f64::max);
    (0.5 * max, (lo, hi))
}

/// Refuse a stabilisation so large that the dynamics freeze. A growing mode's relative change in
/// one step, `Δt M λ (D − κλ) / (1 + Δt M λ (S + κλ))`, rises with Δt towards `(D − κλ)/(S + κλ)`
/// and so stays below `D/S` for every step, where `D = max(−f0'')` over the spinodal region.
/// Once `D/S < time.tol` no step, however long, changes the pattern by as much as the tolerance:
/// step doubling cannot tell the slowed path from the true one, the controller grows the step to
/// `dt_max`, and the run ends "successfully" near the field of t = 0: the bound is where silent
/// wrong answers begin (measured: `results/stiff/README.md`, "The semi-implicit stabilisation").
/// With fixed steps it means at least 1/tol steps per e-fold of the pattern. Deep quenches of logarithmic free energies need
/// the convex-splitting scheme, whose stability does not rest on S (`time.scheme = "auto"`
/// picks it from q > 160, or q > 70 with a degenerate mobility, well before this bound).
fn refuse_frozen(scene: &Scene, s: f64, params: &SemiImplicitConfig) -> Result<()> {
    let fe = &*scene.free_energy;
    let Some((_, _, drive)) = super::auto::stiffness(fe) else {
        return Ok(());
    };
    let tol = params.step.tol;
    if drive < tol * s {
        let origin = match params.stabilization {
            Some(_) => "time.stabilization",
            None => "the derived stabilisation (½ max f0'' up to the binodal)",
        };
        let fix = if fe.has_convex_split() {
            "use time.scheme = \"convex_splitting\" or \"auto\""
        } else {
            "lower time.stabilization"
        };
        return Err(crate::bad_input!(
            "key `time.scheme` = \"semi_implicit\": {origin} S = {s:.4e} is {:.3e} times the largest −f0'' ({}); every step, of any length, changes the pattern by less than {:.2e} of itself, below time.tol = {tol:e}, so the field would freeze at its initial state; {fix}",
            s / drive,
            crate::numbers::sig(drive),
            drive / s
        ));
    }
    Ok(())
}

impl TimeStepper for SemiImplicit<'_> {
    fn time(&self) -> f64 {
        self.clock.t
    }

    fn steps(&self) -> u64 {
        self.clock.steps
    }

    fn step(&mut self, c: &mut [f64], t_stop: f64) -> Result<StepReport> {
        if self.clock.steps == 0 {
            self.levels.explicit_parts(c, false);
        }
        self.clock.step(&mut self.levels, c, t_stop)
    }

    fn save_state(&self) -> StepperState {
        let (k, l) = (&self.clock, &self.levels);
        StepperState::SemiImplicit(SemiImplicitState {
            t: k.t,
            steps: k.steps,
            stabilization: l.stabilization,
            s_range: l.s_range,
            s_fixed: l.s_fixed,
            now_dt: k.now_dt,
            last_dt: k.last_dt,
            prev_c: l.prev.c.clone(),
            controller: k.controller.as_ref().map(|c| c.save_state()),
        })
    }

    /// The explicit parts L g(c) of both levels are recomputed from c with the saved S: they are
    /// always `explicit_part(S, ·)` of their level (`set_stabilization` keeps it so), and that
    /// function is deterministic, so the restored history is bitwise the saved one.
    fn restore_state(&mut self, state: &StepperState, c: &[f64]) -> Result<()> {
        let s = match state {
            StepperState::SemiImplicit(s) => s,
            _ => {
                return Err(crate::bad_input!(
                    "the checkpoint is of another scheme, but time.scheme = \"semi_implicit\""
                ))
            }
        };
        let n = self.levels.scene.len();
        if s.prev_c.len() != n || c.len() != n {
            return Err(crate::bad_input!(
                "the checkpoint holds {} particles, the scene {n}",
                s.prev_c.len()
            ));
        }
        self.clock
            .restore_parts(s.t, s.steps, (s.now_dt, s.last_dt), &s.controller)?;
        let l = &mut self.levels;
        l.s_range = s.s_range;
        l.s_fixed = s.s_fixed;
        l.prev.c.copy_from_slice(&s.prev_c);
        l.set_stabilization(s.stabilization, c, s.now_dt.is_some());
        Ok(())
    }

    fn describe(&self) -> String {
        let mode = self.clock.describe();
        let l = &self.levels;
        let mobility = match l.variable {
            Some(_) => format!(
                ", variable mobility (implicit part at M_ref = {})",
                l.scene.mobility
            ),
            None => String::new(),
        };
        format!(
            "semi-implicit order {} ({mode}), stabilisation S = {}, {} solver{mobility}",
            l.order,
            crate::numbers::sig(l.stabilization),
            l.solver.name()
        )
    }
}

#[cfg(test)]
mod state_tests {
    use super::*;

    /// The restored history (including the recomputed L g of both levels) is bitwise the saved
    /// one, so a resumed run continues exactly; checked for periodic/FFT, free-surface/direct and a
    /// degenerate mobility.
    #[test]
    fn restored_history_is_bitwise_the_saved_one() {
        for extra in [
            "domain.boundary=[\"periodic\",\"periodic\"]",
            "domain.boundary=[\"periodic\",\"free_surface\"]",
            "model.mobility={ kind = \"degenerate\", m0 = 1.0 }",
        ] {
            let cfg = crate::config::parse(
                crate::config::VALIDATION_SCENE,
                "test",
                &[
                    "domain.particles=[24,24]".into(),
                    "time.scheme=semi_implicit".into(),
                    "time.t_end=20.0".into(),
                    "output.vtk_times=[]".into(),
                    extra.into(),
                ],
            )
            .unwrap();
            let scene = Scene::build(cfg).unwrap();
            let crate::config::Scheme::SemiImplicit(params) = &scene.config.time.scheme else {
                panic!("the validation scene is semi-implicit")
            };
            let mut c = scene.initial_field().unwrap();
            let mut a = SemiImplicit::new(&scene, params, &scene.config.solver, &c).unwrap();
            for _ in 0..12 {
                a.step(&mut c, 20.0).unwrap();
            }
            let state = a.save_state();
            let mut b = SemiImplicit::new(&scene, params, &scene.config.solver, &c).unwrap();
            b.restore_state(&state, &c).unwrap();
            assert_eq!(b.save_state(), state);
            assert_eq!(a.levels.now_lg, b.levels.now_lg, "{extra}: now_lg");
            assert_eq!(a.levels.prev.lg, b.levels.prev.lg, "{extra}: prev.lg");
            let mut c2 = c.clone();
            for _ in 0..5 {
                let ra = a.step(&mut c, 20.0).unwrap();
                let rb = b.step(&mut c2, 20.0).unwrap();
                assert_eq!(ra.dt, rb.dt);
            }
            assert_eq!(c, c2, "{extra}: fields after five more steps");
        }
    }
}
