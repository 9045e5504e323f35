//! The paper's scheme: forward Euler on `dc/dt = L_M μ` with a fixed step — `M L μ` for a
//! constant mobility, the pair-averaged operator of Eq. 17 with M at cⁿ for a variable one.

use super::{check_field, chemical_potential, StepReport, StepperState, TimeStepper};
use crate::bad_input;
use crate::error::Result;
use crate::operators::MobilityLaplacian;
use crate::scene::Scene;
use rayon::prelude::*;

pub struct Explicit<'a> {
    scene: &'a Scene,
    dt: f64,
    steps: u64,
    lc: Vec<f64>,
    mu: Vec<f64>,
    lmu: Vec<f64>,
    /// L_M for a variable mobility, refreshed from cⁿ every step.
    variable: Option<MobilityLaplacian<'a>>,
}

impl<'a> Explicit<'a> {
    pub fn new(scene: &'a Scene, dt: f64) -> Self {
        let n = scene.len();
        Explicit {
            scene,
            dt,
            steps: 0,
            lc: vec![0.0; n],
            mu: vec![0.0; n],
            lmu: vec![0.0; n],
            variable: scene.mobility_operator(),
        }
    }
}

impl TimeStepper for Explicit<'_> {
    fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn step(&mut self, c: &mut [f64], _t_stop: f64) -> Result<StepReport> {
        let s = self.scene;
        chemical_potential(s, c, &mut self.lc, &mut self.mu);
        let a = match &mut self.variable {
            Some(op) => {
                let law = s.mobility_law;
                op.refresh(c, |c| law.at(c));
                op.apply(&self.mu, &mut self.lmu);
                self.dt
            }
            None => {
                s.laplacian.apply(&self.mu, &mut self.lmu);
                self.dt * s.mobility
            }
        };
        c.par_chunks_mut(4096)
            .zip(self.lmu.par_chunks(4096))
            .for_each(|(c, l)| {
                for (c, &l) in c.iter_mut().zip(l) {
                    *c += a * l;
                }
            });
        self.steps += 1;
        check_field(c, s.free_energy.is_logarithmic(), self.steps, self.time())?;
        Ok(StepReport {
            dt: self.dt,
            ..StepReport::default()
        })
    }

    fn describe(&self) -> String {
        let mobility = if self.variable.is_some() {
            ", variable mobility"
        } else {
            ""
        };
        format!("explicit Euler, dt = {}{mobility}", self.dt)
    }

    fn save_state(&self) -> StepperState {
        StepperState::Explicit { steps: self.steps }
    }

    fn restore_state(&mut self, state: &StepperState, _c: &[f64]) -> Result<()> {
        match state {
            StepperState::Explicit { steps } => {
                self.steps = *steps;
                Ok(())
            }
            _ => Err(bad_input!(
                "the checkpoint is of an implicit run, but time.scheme = \"explicit\""
            )),
        }
    }
}
