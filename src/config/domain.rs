//! `[domain]`: the box — particles per axis, spacing, each axis's boundary — and the particles in
//! it: the lattice, a perturbed lattice, a file's points, or rings filling a disc or an annulus.

use crate::bad_input;
use crate::error::Result;
use crate::geometry::{Boundary, Lattice};
use crate::validate::positive;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct Domain {
    /// Particles per axis; the dimension is their number. With a disc or an annulus, the box.
    pub particles: Vec<usize>,
    /// Lattice spacing L0 (length units).
    #[serde(default = "one")]
    pub spacing: f64,
    /// One per axis.
    pub boundary: Vec<Boundary>,
    /// How the particles are placed in the box (or the shape).
    #[serde(default, skip_serializing_if = "Arrangement::is_lattice")]
    pub arrangement: Arrangement,
    /// `perturbed`: the largest displacement along each axis, in spacings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
    /// `perturbed`: the seed of the displacements.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// `file`: the positions, a CSV with header `x,y[,z]` (further columns ignored). Relative to
    /// the scene file when given in it; recorded as an absolute path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// The region the particles fill, centred in the box.
    #[serde(default, skip_serializing_if = "Shape::is_box")]
    pub shape: Shape,
    /// `disc`: its radius, in spacings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// `annulus`: its radii, in spacings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inner_radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outer_radius: Option<f64>,
}

/// `domain.arrangement`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Arrangement {
    /// Particle (i0, i1, ..) at ((i0 + ½)·L0, ..): the paper's set.
    #[default]
    Lattice,
    /// The lattice (or the rings), each particle displaced by a uniform draw in
    /// [−amplitude, amplitude]·L0 along each axis.
    Perturbed,
    /// The points of `domain.path`.
    File,
}

impl Arrangement {
    fn is_lattice(&self) -> bool {
        *self == Arrangement::Lattice
    }
}

/// `domain.shape`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// The whole box.
    #[default]
    Box,
    /// A disc of `radius`, its edge a free surface.
    Disc,
    /// The ring between `inner_radius` and `outer_radius`, both edges free surfaces.
    Annulus,
}

impl Shape {
    fn is_box(&self) -> bool {
        *self == Shape::Box
    }
}

fn one() -> f64 {
    1.0
}

impl Domain {
    pub(crate) fn dim(&self) -> usize {
        self.particles.len()
    }

    /// The number of lattice sites of the box (an estimate of the particles of another set).
    pub(crate) fn particle_count(&self) -> f64 {
        self.particles.iter().map(|&n| n as f64).product()
    }

    /// Edge length of the box along `axis`.
    pub(crate) fn box_length(&self, axis: usize) -> f64 {
        self.particles[axis] as f64 * self.spacing
    }

    /// The box: a lattice of sites, whose particles are those of the scene when
    /// [`Domain::is_lattice`].
    pub fn lattice(&self) -> Lattice {
        Lattice::new(self.particles.clone(), self.spacing, self.boundary.clone())
    }

    /// Whether the particles are the box's lattice sites, in lattice order.
    pub fn is_lattice(&self) -> bool {
        self.arrangement == Arrangement::Lattice && self.shape == Shape::Box
    }

    /// `(inner, outer)` radius of the shape in length units, or `None` for the box.
    pub(crate) fn radii(&self) -> Option<(f64, f64)> {
        let h = self.spacing;
        match self.shape {
            Shape::Box => None,
            Shape::Disc => Some((0.0, self.radius? * h)),
            Shape::Annulus => Some((self.inner_radius? * h, self.outer_radius? * h)),
        }
    }

    /// The box's centre.
    pub(crate) fn centre(&self) -> [f64; 3] {
        let mut c = [0.0; 3];
        for (a, x) in c.iter_mut().enumerate().take(self.dim()) {
            *x = 0.5 * self.box_length(a);
        }
        c
    }

    /// The volume (area in 2D) the particles fill.
    pub(crate) fn region_volume(&self) -> f64 {
        match self.radii() {
            Some((r0, r1)) => std::f64::consts::PI * (r1 * r1 - r0 * r0),
            None => (0..self.dim()).map(|a| self.box_length(a)).product(),
        }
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
        self.validate_arrangement()?;
        self.validate_shape()
    }

    /// Each arrangement's own keys, and only those.
    fn validate_arrangement(&self) -> Result<()> {
        let misplaced = |key: &str, owner: &str| {
            bad_input!(
                "key `domain.{key}` belongs to `domain.arrangement = \"{owner}\"`, but the arrangement is \"{}\"",
                self.arrangement_name()
            )
        };
        if self.arrangement != Arrangement::Perturbed {
            if self.amplitude.is_some() {
                return Err(misplaced("amplitude", "perturbed"));
            }
            if self.seed.is_some() {
                return Err(misplaced("seed", "perturbed"));
            }
        }
        if self.arrangement != Arrangement::File && self.path.is_some() {
            return Err(misplaced("path", "file"));
        }
        match self.arrangement {
            Arrangement::Perturbed => {
                let a = self.amplitude.ok_or_else(|| {
                    bad_input!("key `domain.amplitude` is required with `domain.arrangement = \"perturbed\"`: the largest displacement per axis, in spacings, in [0, 0.5)")
                })?;
                if !(0.0..0.5).contains(&a) {
                    return Err(bad_input!(
                        "key `domain.amplitude` = {a}: must lie in [0, 0.5) spacings, so no particle leaves its cell and no two meet"
                    ));
                }
            }
            Arrangement::File if self.path.is_none() => {
                return Err(bad_input!(
                    "key `domain.path` is required with `domain.arrangement = \"file\"`: a CSV of positions with header `{}`",
                    ["x", "y", "z"][..self.dim()].join(",")
                ))
            }
            _ => {}
        }
        Ok(())
    }

    /// The particle set in words, for `sphch check`.
    pub(crate) fn describe(&self) -> String {
        let base = match (self.shape, self.radii()) {
            (_, None) => "the box's lattice".to_string(),
            (Shape::Disc, Some((_, r1))) => format!(
                "rings filling a disc of radius {} spacings",
                r1 / self.spacing
            ),
            (_, Some((r0, r1))) => format!(
                "rings filling an annulus of radii {} and {} spacings",
                r0 / self.spacing,
                r1 / self.spacing
            ),
        };
        match self.arrangement {
            Arrangement::Lattice => base,
            Arrangement::Perturbed => format!(
                "{base}, each particle displaced by up to {} spacings per axis (seed {})",
                self.amplitude.unwrap_or(0.0),
                self.seed.unwrap_or(0)
            ),
            Arrangement::File => format!(
                "the points of {}",
                self.path.as_deref().unwrap_or(Path::new("?")).display()
            ),
        }
    }

    fn arrangement_name(&self) -> &'static str {
        match self.arrangement {
            Arrangement::Lattice => "lattice",
            Arrangement::Perturbed => "perturbed",
            Arrangement::File => "file",
        }
    }

    /// A disc or an annulus: 2D, inside a box with free surfaces, its radii in order.
    fn validate_shape(&self) -> Result<()> {
        let name = match self.shape {
            Shape::Box => "box",
            Shape::Disc => "disc",
            Shape::Annulus => "annulus",
        };
        let keys: [(&str, Option<f64>, Shape); 3] = [
            ("radius", self.radius, Shape::Disc),
            ("inner_radius", self.inner_radius, Shape::Annulus),
            ("outer_radius", self.outer_radius, Shape::Annulus),
        ];
        for (key, value, owner) in keys {
            match (value, self.shape == owner) {
                (Some(_), false) => {
                    return Err(bad_input!(
                        "key `domain.{key}` belongs to `domain.shape = \"{}\"`, but the shape is \"{name}\"",
                        if owner == Shape::Disc { "disc" } else { "annulus" }
                    ))
                }
                (None, true) => {
                    return Err(bad_input!(
                        "key `domain.{key}` is required with `domain.shape = \"{name}\"` (in spacings)"
                    ))
                }
                (Some(r), true) => {
                    positive(r, &format!("domain.{key}"))?;
                }
                _ => {}
            }
        }
        let Some((r0, r1)) = self.radii() else {
            return Ok(());
        };
        if self.dim() != 2 {
            return Err(bad_input!(
                "key `domain.shape` = \"{name}\": a 2D shape; give `domain.particles = [nx, ny]`"
            ));
        }
        if self.boundary.iter().any(|b| *b != Boundary::FreeSurface) {
            return Err(bad_input!(
                "key `domain.boundary`: a {name} has its own free surface; give [\"free_surface\", \"free_surface\"] for its box"
            ));
        }
        let h = self.spacing;
        if r1 - r0 < 2.0 * h {
            return Err(match self.shape {
                Shape::Disc => bad_input!(
                    "key `domain.radius` = {}: must be at least 2 spacings",
                    r1 / h
                ),
                _ => bad_input!(
                    "keys `domain.inner_radius` = {}, `domain.outer_radius` = {}: the annulus must be at least 2 spacings wide",
                    r0 / h,
                    r1 / h
                ),
            });
        }
        let fits = (0..2).all(|a| 2.0 * r1 <= self.box_length(a));
        if !fits {
            return Err(bad_input!(
                "key `domain.{}` = {}: the {name} (diameter {} spacings) does not fit in the box of {:?} spacings; enlarge `domain.particles`",
                if self.shape == Shape::Disc { "radius" } else { "outer_radius" },
                r1 / h,
                2.0 * r1 / h,
                self.particles
            ));
        }
        Ok(())
    }
}
