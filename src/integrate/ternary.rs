//! Convex splitting for the ternary model (issue #11): the time stepper of a `TernaryScene`, on the
//! 2N vector (φ_P at every particle, then φ_N). Each step is solved by `newton::ternary`; orders
//! 1 and 2, fixed or adaptive steps (step doubling, as the binary scheme, whose measurements chose
//! it), the variable-step BDF2 ratio limit of the controller, steps landing on output times.
//!
//! An adaptive attempt solves the full step and the first half step side by side, each with its
//! own Newton work space and preconditioners (the two start from the same level and do not depend
//! on each other); the second half step follows, with the operators' rows in parallel on large
//! scenes (as a fixed step). Each row and each inner product is summed in the same order either
//! way, so the result does not depend on the number of threads.

use super::controller::{Attempt, StepClock};
use super::newton::ternary::{inside_simplex, StepParams, StepStart, TernaryNewton};
use super::newton::{NewtonError, NewtonOptions, SolveCost, RESTART};
use super::thermal_noise::ThermalNoise;
use super::{StepFailure, StepReport, StepperState, TimeStepper};
use crate::config::{SolverConfig, StepControl, TernaryMobility};
use crate::error::Result;
use crate::linsolve::LinearSolver;
use crate::model::symmetric_eigenvalues;
use crate::scene::TernaryScene;

/// A Newton solver with its preconditioners, one per field.
struct Worker<'a> {
    newton: TernaryNewton<'a>,
    solvers: [Box<dyn LinearSolver + 'a>; 2],
}

impl<'a> Worker<'a> {
    fn new(scene: &'a TernaryScene, solver: &SolverConfig) -> Result<Self> {
        let solver = || crate::linsolve::for_scene(scene, solver);
        Ok(Worker {
            newton: TernaryNewton::new(scene),
            solvers: [solver()?, solver()?],
        })
    }

    fn solve(
        &mut self,
        scene: &TernaryScene,
        p: &StepParams,
        start: StepStart,
        dt: f64,
        out: &mut [f64],
    ) -> std::result::Result<SolveCost, NewtonError> {
        self.newton
            .solve_step(scene, &mut self.solvers, p, start, dt, out)
    }
}

pub struct TernaryConvexSplitting<'a> {
    clock: StepClock,
    levels: Levels<'a>,
}

/// The scheme's levels, solvers and noise: what an attempt uses besides the clock.
struct Levels<'a> {
    scene: &'a TernaryScene,
    /// The full step's (and the second half step's) solver, and the first half step's when
    /// adaptive.
    main: Worker<'a>,
    side: Option<Worker<'a>>,
    params: StepParams,
    prev: Vec<f64>,
    /// Results of an attempt: the full step, the first half step, the two half steps.
    full: Vec<f64>,
    half: Vec<f64>,
    double: Vec<f64>,
    /// The thermal noise and the increment of the step being tried (empty without noise).
    noise: Option<ThermalNoise>,
    xi: Vec<f64>,
    /// Whether a solve that runs alone runs the operators' rows in parallel.
    rows_in_parallel: bool,
}

impl<'a> TernaryConvexSplitting<'a> {
    /// The stepper `time.scheme` asks for: convex splitting (or `auto`, which picks it: the
    /// stabilised schemes do not hold φ inside the simplex).
    pub fn for_scene(
        scene: &'a TernaryScene,
        scheme: &crate::config::Scheme,
        solver: &SolverConfig,
    ) -> Result<Self> {
        match scheme.convex_splitting_control() {
            Some(t) => Self::new(scene, t, solver),
            None => Err(crate::bad_input!(
                "key `time.scheme`: a ternary scene is stepped by \"convex_splitting\" (or \"auto\", which picks it), the only scheme here that keeps every fraction inside the simplex"
            )),
        }
    }

    pub fn new(scene: &'a TernaryScene, t: &StepControl, solver: &SolverConfig) -> Result<Self> {
        let n = 2 * scene.len();
        // The scene's checks allow noise only with fixed steps of order 1.
        let noise = scene.noise;
        let ell = symmetric_eigenvalues(scene.free_energy.split().cave_hessian())[0].abs();
        // The reference mobility of the Douglas–Dupont term: the largest eigenvalue of a
        // constant M; for M(φ), the largest value its diagonal takes, m_a/4.
        let m_ref = match scene.mobility {
            TernaryMobility::Scalar(m) => m,
            TernaryMobility::Matrix(m) => {
                symmetric_eigenvalues([[m[0][0], m[0][1]], [m[0][1], m[1][1]]])[1]
            }
            TernaryMobility::Composition { m_p, m_n } => 0.25 * m_p.max(m_n),
        };
        let z = || vec![0.0; n];
        Ok(TernaryConvexSplitting {
            clock: StepClock::new(t, 2),
            levels: Levels {
                scene,
                main: Worker::new(scene, solver)?,
                side: if t.adaptive {
                    Some(Worker::new(scene, solver)?)
                } else {
                    None
                },
                params: StepParams {
                    order: t.order,
                    newton: NewtonOptions::for_ternary(solver.newton_tol, solver.max_iterations),
                    dd: ell * ell / 16.0,
                    m_ref,
                    total_volume: scene.volume.iter().sum(),
                },
                prev: z(),
                full: z(),
                half: z(),
                double: z(),
                noise: (noise.strength > 0.0).then(|| ThermalNoise::new(scene, noise)),
                xi: if noise.strength > 0.0 {
                    z()
                } else {
                    Vec::new()
                },
                rows_in_parallel: scene.len() >= PARALLEL_FROM,
            },
        })
    }
}

impl Levels<'_> {
    /// One attempt of `dt` from `phi`: into `full`, and when adaptive also the two half steps
    /// into `half` and `double` (the second starting from what the full step found).
    fn solve(
        &mut self,
        phi: &[f64],
        dt: f64,
        clock: &StepClock,
    ) -> std::result::Result<SolveCost, NewtonError> {
        let (scene, p) = (self.scene, &self.params);
        let prev = clock.now_dt.map(|d| (&self.prev[..], d));
        let start = StepStart {
            phi,
            prev,
            guess: None,
            noise: self.noise.as_ref().map(|_| &self.xi[..]),
        };
        let (main, full, half) = (&mut self.main, &mut self.full, &mut self.half);
        let Some(side) = self.side.as_mut() else {
            main.newton.parallel = self.rows_in_parallel;
            return main.solve(scene, p, start, dt, full);
        };
        main.newton.parallel = false;
        let (c0, c1) = rayon::join(
            || main.solve(scene, p, start, dt, full),
            || side.solve(scene, p, start, 0.5 * dt, half),
        );
        let (c0, c1) = (c0?, c1?);
        let second = StepStart {
            phi: &self.half,
            prev: Some((phi, 0.5 * dt)),
            guess: Some(&self.full),
            noise: None,
        };
        self.main.newton.parallel = self.rows_in_parallel;
        let c2 = self
            .main
            .solve(scene, p, second, 0.5 * dt, &mut self.double)?;
        Ok(c0 + c1 + c2)
    }
}

impl Attempt for Levels<'_> {
    fn attempt(
        &mut self,
        phi: &[f64],
        dt: f64,
        clock: &StepClock,
    ) -> std::result::Result<SolveCost, StepFailure> {
        if let Some(noise) = self.noise.as_mut() {
            noise.draw(self.scene, phi, clock.steps, dt, &mut self.xi);
        }
        let cost = self.solve(phi, dt, clock)?;
        // Adaptive: the half step becomes the next step's previous level, so it is checked too.
        if clock.adaptive() {
            check_simplex(&self.half).map_err(StepFailure::Field)?;
            check_simplex(&self.double).map_err(StepFailure::Field)?;
        } else {
            check_simplex(&self.full).map_err(StepFailure::Field)?;
        }
        Ok(cost)
    }

    fn results(&self) -> (&[f64], &[f64]) {
        (&self.full, &self.double)
    }

    /// Shift the history. Adaptive steps end on the second half step.
    fn take(&mut self, phi: &mut [f64], adaptive: bool) {
        if adaptive {
            std::mem::swap(&mut self.prev, &mut self.half);
            phi.copy_from_slice(&self.double);
        } else {
            self.prev.copy_from_slice(phi);
            phi.copy_from_slice(&self.full);
        }
    }
}

/// Particles from which a solve that runs alone runs its rows in parallel: below, the scheduler's
/// hand-over costs about what it gains (`results/newton-engine/README.md`).
const PARALLEL_FROM: usize = 1 << 15;

/// Bytes of the ternary stepper's work space for `n` particles with `neighbours` each: per Newton
/// worker (two when adaptive) 50 vectors of N, the GMRES basis of (RESTART + 1) vectors of 2N,
/// the three pair operators of a composition-dependent M (without pair weights on layer
/// stencils, `layered`) and one more preconditioner than the
/// scene's estimate counts (`preconditioner` bytes each); the stepper's four levels of 2N; the
/// thermal noise's pairs and scratch.
pub(crate) fn work_bytes(
    n: f64,
    neighbours: f64,
    adaptive: bool,
    variable_mobility: bool,
    layered: bool,
    noise: bool,
    preconditioner: f64,
) -> f64 {
    let pairs = n * neighbours;
    // M and the stencil applied to it; and the pair weights with their rows, unless on stencils.
    let operators = match (variable_mobility, layered) {
        (false, _) => 0.0,
        (true, true) => 3.0 * 16.0 * n,
        (true, false) => 3.0 * (12.0 * (pairs + n) + 16.0 * n),
    };
    let worker = 8.0 * n * (50.0 + 2.0 * (RESTART + 1) as f64) + operators + preconditioner;
    let workers = if adaptive { 2.0 } else { 1.0 };
    let noise = if noise { 8.0 * pairs + 40.0 * n } else { 0.0 };
    workers * worker + preconditioner * (workers - 1.0) + 8.0 * 8.0 * n + noise
}

/// Every value finite and every fraction positive, or the first particle where not.
pub(crate) fn check_simplex(phi: &[f64]) -> std::result::Result<(), String> {
    if inside_simplex(phi) {
        return Ok(());
    }
    let n = phi.len() / 2;
    let i = (0..n)
        .find(|&i| !(phi[i] > 0.0 && phi[n + i] > 0.0 && 1.0 - phi[i] - phi[n + i] > 0.0))
        .unwrap_or(0);
    Err(format!(
        "the composition left the simplex at particle {i}: phi_p = {}, phi_n = {}, phi_s = {}",
        phi[i],
        phi[n + i],
        1.0 - phi[i] - phi[n + i]
    ))
}

impl TimeStepper for TernaryConvexSplitting<'_> {
    fn time(&self) -> f64 {
        self.clock.t
    }

    fn steps(&self) -> u64 {
        self.clock.steps
    }

    fn step(&mut self, phi: &mut [f64], t_stop: f64) -> Result<StepReport> {
        self.clock.step(&mut self.levels, phi, t_stop)
    }

    fn save_state(&self) -> StepperState {
        StepperState::ConvexSplitting(self.clock.save(self.levels.prev.clone(), Vec::new()))
    }

    fn restore_state(&mut self, state: &StepperState, phi: &[f64]) -> Result<()> {
        let StepperState::ConvexSplitting(s) = state else {
            return Err(crate::bad_input!(
                "the checkpoint is of another scheme, but a ternary scene is stepped by convex splitting"
            ));
        };
        let n = self.levels.prev.len();
        if s.prev_c.len() != n || phi.len() != n {
            return Err(crate::bad_input!(
                "the checkpoint holds {} values, the ternary scene {n} (two fields)",
                s.prev_c.len()
            ));
        }
        self.clock.restore(s)?;
        self.levels.prev.copy_from_slice(&s.prev_c);
        Ok(())
    }

    fn describe(&self) -> String {
        let n = self.levels.scene.noise;
        let cap = if n.cap > 0.0 {
            format!(", cap {}", n.cap)
        } else {
            String::new()
        };
        let noise = if n.strength > 0.0 {
            format!(
                ", thermal noise ε = {:e} (seed {}{cap})",
                n.strength, n.seed
            )
        } else {
            String::new()
        };
        format!(
            "ternary convex splitting order {} ({}), Newton tol = {:e}, GMRES with the {} solver as preconditioner{noise}",
            self.levels.params.order,
            self.clock.describe(),
            self.levels.params.newton.tol,
            self.levels.main.solvers[0].name()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::TernaryConvexSplitting;
    use crate::integrate::TimeStepper;
    use crate::scene::TernaryScene;

    /// Rows in parallel give the serial fields bitwise: noisy fixed steps of a small NIPS film
    /// (composition-dependent mobility, layer stencils, Fourier-banded preconditioner).
    #[test]
    fn rows_in_parallel_give_the_serial_fields_bitwise() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/nips.toml");
        let sets = [
            "domain.particles=[48,40]",
            "initial.layers=[{ y_max = 14.0, phi = [0.2, 0.25] }, { phi = [0.006, 0.98] }]",
            "model.mobility_p=0.03",
            "model.noise=1e-4",
            "time.adaptive=false",
            "time.order=1",
            "time.dt=4.0",
        ]
        .map(String::from);
        let cfg = crate::config::load(Some(&path), &sets).unwrap().scene;
        let scene = TernaryScene::build(cfg).unwrap();
        let fields = |parallel: bool| {
            let mut stepper = TernaryConvexSplitting::for_scene(
                &scene,
                &scene.config.time.scheme,
                &scene.config.solver,
            )
            .unwrap();
            stepper.levels.rows_in_parallel = parallel;
            let mut phi = scene.initial_field().unwrap();
            for _ in 0..3 {
                stepper.step(&mut phi, 1e9).unwrap();
            }
            phi
        };
        let (serial, parallel) = (fields(false), fields(true));
        let initial = scene.initial_field().unwrap();
        assert!(serial.iter().zip(&initial).any(|(a, b)| a != b));
        assert!(serial
            .iter()
            .zip(&parallel)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
