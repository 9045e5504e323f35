//! Convex splitting for logarithmic free energies (Chen, Wang, Wang & Wise, J. Comput. Phys. X 3
//! (2019) 100031): f0 = f_vex + f_cave with the convex, singular part f_vex (the entropy) and the
//! κ term implicit, the concave part f_cave (ω c(1−c), χ c(1−c)) explicit.
//!
//! - order 1: `(c − cⁿ)/Δt = M L [f_vex'(c) + f_cave'(cⁿ) − κ L c]`;
//! - order 2: variable-step BDF2 with ω = Δtₙ/Δtₙ₋₁, γ₀ = (1+2ω)/(1+ω),
//!   `γ₀ c − (1+ω) cⁿ + ω²/(1+ω) cⁿ⁻¹ = Δt M L μ`,
//!   `μ = f_vex'(c) + f_cave'((1+ω) cⁿ − ω cⁿ⁻¹) − κ L c − A Δt M L (c − cⁿ)` with the
//!   Douglas–Dupont coefficient A = ℓ²/16, ℓ = max |f_cave''| (Yan, Chen, Wang & Wise 2018 prove
//!   energy stability for A ≥ 1/16 with ℓ = 1; the bound scales as ℓ²/M).
//!
//! Either step is `c − b = −τ K μ(c)` with K = −L, τ = Δt M/γ₀ and b of the mass of cⁿ: the
//! Euler–Lagrange equation of a strictly convex functional, solved by the damped Newton–Krylov
//! engine (`newton`): in the H⁻¹ form with CG under a constant mobility (`newton::hm1`), in the
//! primal form with GMRES under a variable one (`newton::mobility`). A step that does not
//! converge is rejected, never accepted.
//!
//! Adaptive steps use step doubling (one step of Δt against two of Δt/2, three solves): it sees
//! every error that depends on Δt, the Douglas–Dupont term's and the splitting's included, where
//! the embedded BDF1/BDF2 difference measures the first-order solution's error and took 15 times
//! the steps (`results/newton-engine/README.md`).

use super::controller::{Attempt, StepClock};
use super::newton::hm1::{History, Hm1Newton, StepParams};
use super::newton::mobility::{MobilityNewton, StepStart};
use super::newton::{NewtonError, NewtonOptions, SolveCost};
use super::{check_field, StepFailure, StepReport, StepperState, TimeStepper};
use crate::config::{SolverConfig, StepControl};
use crate::error::Result;
use crate::linsolve::LinearSolver;
use crate::scene::Scene;

pub struct ConvexSplitting<'a> {
    clock: StepClock,
    levels: Levels<'a>,
}

/// The scheme's levels, solver and work space: what an attempt uses besides the clock.
struct Levels<'a> {
    scene: &'a Scene,
    solver: Box<dyn LinearSolver + 'a>,
    params: StepParams,
    /// The state before the current one, with K⁺(now − prev).
    prev_c: Vec<f64>,
    d: Vec<f64>,
    // Results of an attempt: full step (c, d), half step, two half steps.
    full: (Vec<f64>, Vec<f64>),
    half: (Vec<f64>, Vec<f64>),
    double: (Vec<f64>, Vec<f64>),
    /// Newton's start for the first half step.
    guess: Vec<f64>,
    newton: Newton<'a>,
}

/// The nonlinear solver: the H⁻¹ form under a constant mobility, the primal one under M(c). The
/// H⁻¹ images `d` are not used by the primal form and stay zero there.
enum Newton<'a> {
    Constant(Hm1Newton),
    Variable(MobilityNewton<'a>),
}

impl<'a> ConvexSplitting<'a> {
    pub fn new(scene: &'a Scene, t: &StepControl, solver: &SolverConfig) -> Result<Self> {
        let fe = &*scene.free_energy;
        if !fe.has_convex_split() {
            return Err(crate::bad_input!(
                "key `time.scheme` = \"convex_splitting\" needs a logarithmic free energy (regular_solution or flory_huggins)"
            ));
        }
        let tol = solver.newton_tol;
        let mut linear = crate::linsolve::for_scene(scene, solver)?;
        let n = scene.len();
        let (newton, options) = match MobilityNewton::new(scene) {
            Some(m) => (
                Newton::Variable(m),
                NewtonOptions::for_gmres(tol, solver.max_iterations),
            ),
            None => (
                Newton::Constant(Hm1Newton::new(n, &mut *linear)),
                NewtonOptions::for_cg(tol, solver.max_iterations),
            ),
        };
        let l = fe.cave_curvature();
        let z = || vec![0.0; n];
        Ok(ConvexSplitting {
            clock: StepClock::new(t, 1),
            levels: Levels {
                scene,
                solver: linear,
                params: StepParams {
                    order: t.order,
                    newton: options,
                    dd: l * l / 16.0,
                    total_volume: scene.volume.iter().sum(),
                },
                prev_c: z(),
                d: z(),
                full: (z(), z()),
                half: (z(), z()),
                double: (z(), z()),
                guess: z(),
                newton,
            },
        })
    }
}

impl Newton<'_> {
    /// One step of `dt` from `from` into `out`.
    fn solve(
        &mut self,
        scene: &Scene,
        solver: &mut dyn LinearSolver,
        p: &StepParams,
        from: History,
        dt: f64,
        out: (&mut [f64], &mut [f64]),
    ) -> std::result::Result<SolveCost, NewtonError> {
        match self {
            Newton::Constant(h) => h.solve_step(scene, solver, p, &from, dt, out),
            Newton::Variable(m) => {
                let History { c, prev, guess, .. } = from;
                m.solve_step(scene, solver, p, StepStart { c, prev, guess }, dt, out.0)
            }
        }
    }
}

impl Attempt for Levels<'_> {
    /// The step's result into `full` (fixed step), and when adaptive the two half steps into
    /// `half` and `double`, each starting from what the full step found.
    fn attempt(
        &mut self,
        c: &[f64],
        dt: f64,
        clock: &StepClock,
    ) -> std::result::Result<SolveCost, StepFailure> {
        let (scene, p, newton) = (self.scene, &self.params, &mut self.newton);
        let solver = &mut *self.solver;
        let now = History {
            c,
            prev: clock.now_dt.map(|d| (&self.prev_c[..], d)),
            d: &self.d,
            guess: None,
        };
        let full = (&mut self.full.0[..], &mut self.full.1[..]);
        let mut cost = newton.solve(scene, solver, p, now, dt, full)?;
        let (step, t) = (clock.steps + 1, clock.t + dt);
        if !clock.adaptive() {
            check_field(&self.full.0, true, step, t)?;
            return Ok(cost);
        }
        // The half steps start from what the full step found: halfway there, and there.
        for (g, (&c, &f)) in self.guess.iter_mut().zip(c.iter().zip(&self.full.0)) {
            *g = 0.5 * (c + f);
        }
        let first = History {
            guess: Some(&self.guess),
            ..now
        };
        let half = (&mut self.half.0[..], &mut self.half.1[..]);
        cost = cost + newton.solve(scene, solver, p, first, 0.5 * dt, half)?;
        let mid = History {
            c: &self.half.0,
            prev: Some((c, 0.5 * dt)),
            d: &self.half.1,
            guess: Some(&self.full.0),
        };
        let double = (&mut self.double.0[..], &mut self.double.1[..]);
        cost = cost + newton.solve(scene, solver, p, mid, 0.5 * dt, double)?;
        check_field(&self.double.0, true, step, t)?;
        Ok(cost)
    }

    fn results(&self) -> (&[f64], &[f64]) {
        (&self.full.0, &self.double.0)
    }

    /// Shift the history. Adaptive steps end on the second half step.
    fn take(&mut self, c: &mut [f64], adaptive: bool) {
        if adaptive {
            std::mem::swap(&mut self.prev_c, &mut self.half.0);
            std::mem::swap(&mut self.d, &mut self.double.1);
            c.copy_from_slice(&self.double.0);
        } else {
            self.prev_c.copy_from_slice(c);
            std::mem::swap(&mut self.d, &mut self.full.1);
            c.copy_from_slice(&self.full.0);
        }
    }
}

impl TimeStepper for ConvexSplitting<'_> {
    fn time(&self) -> f64 {
        self.clock.t
    }

    fn steps(&self) -> u64 {
        self.clock.steps
    }

    fn step(&mut self, c: &mut [f64], t_stop: f64) -> Result<StepReport> {
        self.clock.step(&mut self.levels, c, t_stop)
    }

    fn save_state(&self) -> StepperState {
        let l = &self.levels;
        StepperState::ConvexSplitting(self.clock.save(l.prev_c.clone(), l.d.clone()))
    }

    fn restore_state(&mut self, state: &StepperState, c: &[f64]) -> Result<()> {
        let s = match state {
            StepperState::ConvexSplitting(s) => s,
            _ => {
                return Err(crate::bad_input!(
                    "the checkpoint is of another scheme, but time.scheme = \"convex_splitting\""
                ))
            }
        };
        let n = self.levels.scene.len();
        if s.prev_c.len() != n || s.d.len() != n || c.len() != n {
            return Err(crate::bad_input!(
                "the checkpoint holds {} particles, the scene {n}",
                s.prev_c.len()
            ));
        }
        self.clock.restore(s)?;
        self.levels.prev_c.copy_from_slice(&s.prev_c);
        self.levels.d.copy_from_slice(&s.d);
        Ok(())
    }

    fn describe(&self) -> String {
        let mode = self.clock.describe();
        let (p, solver) = (&self.levels.params, self.levels.solver.name());
        match &self.levels.newton {
            Newton::Constant(_) => format!(
                "convex splitting order {} ({mode}), Newton tol = {:e}, PCG with the {solver} solver",
                p.order, p.newton.tol,
            ),
            Newton::Variable(_) => format!(
                "convex splitting order {} ({mode}), variable mobility (M at {}), Newton tol = {:e}, GMRES with the {solver} solver as preconditioner",
                p.order,
                if p.order == 2 { "the extrapolated c" } else { "c^n" },
                p.newton.tol,
            ),
        }
    }
}
