//! Builds what a scene needs from its configuration, and nothing more: the lattice, neighbour
//! lists, particle volumes (the Shepard pass only where a free surface exists), the Laplacian, the
//! free energy and the initial field.

use crate::bad_input;
use crate::config::{BoundaryKind, FreeEnergyKind, InitialKind, SceneConfig};
use crate::error::Result;
use crate::geometry::{Boundary, Lattice};
use crate::kernel::{Kernel, QuinticSpline};
use crate::model::{DoubleWell, FloryHuggins, FreeEnergy, RegularSolution};
use crate::neighbors::{self, NeighborList};
use crate::operators::{self, Laplacian, Stencil};
use rand::{Rng, SeedableRng};
use std::path::Path;

pub struct Scene {
    pub config: SceneConfig,
    pub lattice: Lattice,
    pub positions: Vec<[f64; 3]>,
    pub kernel: Box<dyn Kernel>,
    pub neighbors: NeighborList,
    /// Particle volumes V_i = m_i/ρ_i.
    pub volume: Vec<f64>,
    /// Unit-property Laplacian (α_i + α_j = 2).
    pub laplacian: Laplacian,
    /// Interior lattice stencil: its symbol gives growth rates and stability limits.
    pub stencil: Stencil,
    pub free_energy: Box<dyn FreeEnergy>,
    pub kappa: f64,
    pub mobility: f64,
}

/// Bytes a scene of `n` particles needs: neighbour list, CSR operator and, for an implicit scheme,
/// the squared operator and a sparse factor (fill-in of a 2D nested dissection, about 8× L²).
pub fn memory_estimate(n: f64, neighbours: f64, implicit: bool) -> f64 {
    let pairs = n * neighbours;
    let base = pairs * (4.0 + 24.0) + (pairs + n) * 12.0 + n * 8.0 * 12.0;
    if implicit {
        base + 9.0 * 4.0 * (pairs + n) * 12.0
    } else {
        base
    }
}

pub fn free_energy(cfg: &SceneConfig) -> Box<dyn FreeEnergy> {
    let m = &cfg.model;
    let v = |x: Option<f64>| x.expect("validated");
    match m.free_energy {
        FreeEnergyKind::RegularSolution => Box::new(RegularSolution {
            omega: v(m.omega),
            kbt: v(m.kbt),
        }),
        FreeEnergyKind::FloryHuggins => Box::new(FloryHuggins {
            kbt: v(m.kbt),
            n1: v(m.n1),
            n2: v(m.n2),
            chi: v(m.chi),
        }),
        FreeEnergyKind::DoubleWell => Box::new(DoubleWell {
            rho_s: v(m.rho_s),
            c_alpha: v(m.c_alpha),
            c_beta: v(m.c_beta),
        }),
    }
}

pub fn lattice(cfg: &SceneConfig) -> Lattice {
    let boundary = cfg
        .domain
        .boundary
        .iter()
        .map(|b| match b {
            BoundaryKind::Periodic => Boundary::Periodic,
            BoundaryKind::FreeSurface => Boundary::FreeSurface,
        })
        .collect();
    Lattice::new(cfg.domain.particles.clone(), cfg.domain.spacing, boundary)
}

pub fn kernel(cfg: &SceneConfig) -> QuinticSpline {
    let support = cfg.kernel.support_in_spacings() * cfg.domain.spacing;
    QuinticSpline::with_support(support, cfg.dim())
}

impl Scene {
    pub fn build(config: SceneConfig) -> Result<Scene> {
        let lattice = lattice(&config);
        let kernel = kernel(&config);
        let positions = lattice.positions();
        let neighbors = neighbors::search(&lattice, &positions, kernel.support_radius());
        let v0 = lattice.particle_volume();
        let mut volume = vec![v0; lattice.len()];
        if !lattice.fully_periodic() {
            // Free surfaces: volumes from the Shepard density (Eqs. 9–10), uniform masses ρ0 V0.
            let mass = vec![v0; lattice.len()];
            let rho = operators::shepard_density(&neighbors, &kernel, &mass, &volume);
            for (v, (m, r)) in volume.iter_mut().zip(mass.iter().zip(&rho)) {
                *v = m / r;
            }
        }
        let matrix = operators::assemble_laplacian(&neighbors, &kernel, &volume, None);
        let stencil = Stencil::lattice(&kernel, lattice.spacing, lattice.dim());
        let periodic_x = (lattice.dim() == 2 && lattice.is_periodic(0))
            .then_some([lattice.counts[0], lattice.counts[1]]);
        let laplacian = Laplacian::new(matrix, periodic_x);
        let free_energy = free_energy(&config);
        Ok(Scene {
            kappa: config.model.kappa,
            mobility: config.model.mobility,
            config,
            lattice,
            positions,
            kernel: Box::new(kernel),
            neighbors,
            volume,
            laplacian,
            stencil,
            free_energy,
        })
    }

    pub fn len(&self) -> usize {
        self.lattice.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lattice.is_empty()
    }

    /// The field at t = 0 (reads the initial file, whose errors name the line).
    pub fn initial_field(&self) -> Result<Vec<f64>> {
        let i = &self.config.initial;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i.seed.unwrap_or(0));
        let amp = i.amplitude.unwrap_or(0.0);
        // One draw per particle in index order, so a layered and a uniform field share their noise.
        let mut noisy = |c0: f64| {
            if amp > 0.0 {
                c0 + rng.gen_range(-amp..=amp)
            } else {
                c0
            }
        };
        let c = match i.kind {
            InitialKind::UniformNoise => {
                let c0 = i.c0.expect("validated");
                (0..self.len()).map(|_| noisy(c0)).collect()
            }
            InitialKind::Layers => self
                .positions
                .iter()
                .map(|p| {
                    let band = i
                        .layers
                        .iter()
                        .find(|l| l.y_max.is_none_or(|y| p[1] < y))
                        .expect("the last band has no y_max");
                    noisy(band.c0)
                })
                .collect(),
            InitialKind::File => read_field_csv(
                i.path.as_ref().expect("validated"),
                &self.lattice,
                self.free_energy.is_logarithmic(),
            )?,
        };
        Ok(c)
    }
}

/// A field from a CSV with header `x,y,c`, one row per particle in any order, matched to the
/// lattice by position within 1e-6 spacing.
pub fn read_field_csv(path: &Path, lattice: &Lattice, log: bool) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad_input!("key `initial.path`: cannot read {}: {e}", path.display()))?;
    let name = path.display();
    let mut lines = text.lines().enumerate();
    let header: Vec<String> = match lines.next() {
        Some((_, h)) => h.split(',').map(|s| s.trim().to_string()).collect(),
        None => {
            return Err(bad_input!(
                "{name}: empty file; expected a header line `x,y,c`"
            ))
        }
    };
    if header != ["x", "y", "c"] {
        return Err(bad_input!(
            "{name}, line 1: header is `{}`; expected `x,y,c`",
            header.join(",")
        ));
    }
    let dim = lattice.dim();
    let mut field = vec![f64::NAN; lattice.len()];
    let mut seen = vec![0usize; lattice.len()];
    for (k, line) in lines {
        let no = k + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        if cols.len() != 3 {
            return Err(bad_input!(
                "{name}, line {no}: {} columns; expected 3 (x,y,c)",
                cols.len()
            ));
        }
        let mut v = [0.0; 3];
        for (a, s) in cols.iter().enumerate() {
            v[a] = s
                .parse::<f64>()
                .map_err(|_| bad_input!("{name}, line {no}: `{s}` is not a number"))?;
            if !v[a].is_finite() {
                return Err(bad_input!(
                    "{name}, line {no}: `{s}` is not a finite number"
                ));
            }
        }
        if log && !(v[2] > 0.0 && v[2] < 1.0) {
            return Err(bad_input!("{name}, line {no}: c = {} lies outside (0, 1), where the logarithmic free energy is defined", v[2]));
        }
        let mut flat = 0usize;
        let mut stride = 1usize;
        for a in 0..dim {
            let s = v[a] / lattice.spacing - 0.5;
            let idx = s.round();
            if (s - idx).abs() > 1e-6 || idx < 0.0 || idx >= lattice.counts[a] as f64 {
                return Err(bad_input!(
                    "{name}, line {no}: position ({}, {}) matches no particle (particles sit at (i + 0.5)·{} within the box)",
                    v[0],
                    v[1],
                    lattice.spacing
                ));
            }
            flat += idx as usize * stride;
            stride *= lattice.counts[a];
        }
        if seen[flat] > 0 {
            return Err(bad_input!(
                "{name}, line {no}: particle at ({}, {}) already given on line {}",
                v[0],
                v[1],
                seen[flat]
            ));
        }
        seen[flat] = no;
        field[flat] = v[2];
    }
    let missing = seen.iter().filter(|&&s| s == 0).count();
    if missing > 0 {
        let first = seen.iter().position(|&s| s == 0).expect("some missing");
        let p = lattice.position(first);
        return Err(bad_input!(
            "{name}: {missing} of {} particles missing (truncated file?), the first at ({}, {})",
            lattice.len(),
            p[0],
            p[1]
        ));
    }
    Ok(field)
}
