//! `[domain]`: the lattice — particles per axis, spacing, and each axis's boundary.

use crate::bad_input;
use crate::error::Result;
use crate::geometry::{Boundary, Lattice};
use crate::validate::positive;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct Domain {
    /// Particles per axis; the dimension is their number.
    pub particles: Vec<usize>,
    /// Lattice spacing L0 (length units).
    #[serde(default = "one")]
    pub spacing: f64,
    /// One per axis.
    pub boundary: Vec<Boundary>,
}

fn one() -> f64 {
    1.0
}

impl Domain {
    pub(crate) fn dim(&self) -> usize {
        self.particles.len()
    }

    pub(crate) fn particle_count(&self) -> f64 {
        self.particles.iter().map(|&n| n as f64).product()
    }

    /// Edge length of the box along `axis`.
    pub(crate) fn box_length(&self, axis: usize) -> f64 {
        self.particles[axis] as f64 * self.spacing
    }

    pub fn lattice(&self) -> Lattice {
        Lattice::new(self.particles.clone(), self.spacing, self.boundary.clone())
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if !matches!(self.dim(), 2 | 3) {
            return Err(bad_input!(
                "key `domain.particles` has {} entries; give [nx, ny] (2D) or [nx, ny, nz] (3D)",
                self.dim()
            ));
        }
        if self.particles.iter().any(|&n| n < 2) {
            return Err(bad_input!(
                "key `domain.particles` = {:?}: every entry must be at least 2",
                self.particles
            ));
        }
        if self.boundary.len() != self.particles.len() {
            return Err(bad_input!(
                "key `domain.boundary` has {} entries but `domain.particles` has {}; give one of \"periodic\" or \"free_surface\" per axis",
                self.boundary.len(),
                self.particles.len()
            ));
        }
        positive(self.spacing, "domain.spacing")?;
        Ok(())
    }
}
