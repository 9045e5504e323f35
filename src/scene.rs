//! Builds what a scene needs from its configuration, and nothing more: the lattice, neighbour
//! lists, particle volumes (the Shepard pass only where a free surface exists), the Laplacian, the
//! free energy and the initial field.

use crate::analysis::interpolate::{shepard_image, ShepardImage};
use crate::bad_input;
use crate::config::{
    InitialConfig, LaplacianKind, Mobility, ModelConfig, SceneConfig, TernaryMobility,
    ThermalNoiseConfig,
};
use crate::error::Result;
use crate::geometry::Lattice;
use crate::kernel::{Kernel, QuinticSpline};
use crate::model::{FloryHugginsTernary, FreeEnergy};
use crate::neighbors::{self, NeighborList};
use crate::operators::{self, Laplacian, Stencil};
use crate::particle_set::{self, Locator};
use rand::{Rng, SeedableRng};
use std::path::Path;

/// What every scene is made of, whatever its model: the particles and their operators.
pub struct Particles {
    pub config: SceneConfig,
    pub lattice: Lattice,
    pub positions: Vec<[f64; 3]>,
    pub kernel: Box<dyn Kernel>,
    /// Particle volumes V_i = m_i/ρ_i.
    pub volume: Vec<f64>,
    /// Unit-property Laplacian (α_i + α_j = 2).
    pub laplacian: Laplacian,
    /// Interior lattice stencil: its symbol gives growth rates and stability limits.
    pub stencil: Stencil,
    /// With the corrected operator, the particles that kept Brookshaw's row (near a free
    /// surface); 0 otherwise.
    pub brookshaw_rows: usize,
}

/// A binary scene: the particles and the model of one field c.
pub struct Scene {
    pub particles: Particles,
    pub free_energy: Box<dyn FreeEnergy>,
    pub kappa: f64,
    /// M for a constant mobility; for a variable one the reference M_ref = max M, the
    /// coefficient of the implicit part and a bound for the explicit stability limit.
    pub mobility: f64,
    /// M(c) as configured.
    pub mobility_law: Mobility,
}

/// A scene is its particles plus a model: the particles' fields read through.
impl std::ops::Deref for Scene {
    type Target = Particles;
    fn deref(&self) -> &Particles {
        &self.particles
    }
}

/// A ternary scene (`model.free_energy = "flory_huggins_ternary"`): the particles and the model of
/// the two fields (φ_P, φ_N).
pub struct TernaryScene {
    pub particles: Particles,
    pub free_energy: FloryHugginsTernary,
    /// κ_P, κ_N.
    pub kappa: [f64; 2],
    pub mobility: TernaryMobility,
    /// The thermal noise (ε = 0 for none).
    pub noise: ThermalNoiseConfig,
}

impl std::ops::Deref for TernaryScene {
    type Target = Particles;
    fn deref(&self) -> &Particles {
        &self.particles
    }
}

pub fn kernel(cfg: &SceneConfig) -> QuinticSpline {
    let support = cfg.kernel.support_in_spacings() * cfg.domain.spacing;
    QuinticSpline::with_support(support, cfg.dim())
}

impl Particles {
    /// The particles, volumes and the Laplacian. Any set other than the box's lattice (see
    /// [`particle_set`]) goes through the neighbour lists and the assembled matrix. On the
    /// lattice: volumes (the Shepard pass only where a free surface exists) and the Laplacian. A 3D lattice periodic in x and y (a box or a film) gets its operator as layer
    /// stencils straight from the kernel, with no neighbour lists and no matrix: at 128³ those
    /// would take 11 GB. Every other lattice goes through the neighbour lists and the assembled
    /// matrix (2D keeps that path so its results stay bitwise what they were).
    pub fn build(config: SceneConfig) -> Result<Particles> {
        let lattice = config.domain.lattice();
        let kernel = kernel(&config);
        let stencil = Stencil::lattice(&kernel, lattice.spacing, lattice.dim());
        if !config.lattice_scene() {
            let set = particle_set::place(&config.domain, &lattice)?;
            let neighbors = neighbors::search(&lattice, &set.positions, kernel.support_radius());
            let (matrix, brookshaw_rows) = match config.kernel.laplacian {
                LaplacianKind::Brookshaw => (
                    operators::assemble_laplacian(&neighbors, &kernel, &set.volume, None),
                    0,
                ),
                LaplacianKind::Corrected => {
                    operators::corrected_laplacian(&neighbors, &kernel, &set.volume, lattice.dim())
                }
            };
            return Ok(Particles {
                config,
                lattice,
                positions: set.positions,
                kernel: Box::new(kernel),
                volume: set.volume,
                laplacian: Laplacian::new(matrix, None),
                stencil,
                brookshaw_rows,
            });
        }
        let positions = lattice.positions();
        let layered = lattice
            .has_layer_stencils()
            .then(|| operators::LayerStencils::on_lattice(&lattice, &kernel))
            .flatten();
        let (laplacian, volume) = match layered {
            Some((layers, volume)) => (Laplacian::from_layers(layers), volume),
            None => Self::assembled(&lattice, &kernel, &positions),
        };
        Ok(Particles {
            config,
            lattice,
            positions,
            kernel: Box::new(kernel),
            volume,
            laplacian,
            stencil,
            brookshaw_rows: 0,
        })
    }

    /// The neighbour-list path: volumes, then the matrix of Eq. 11 (with the row-stencil fast
    /// path on a 2D lattice periodic in x).
    fn assembled(
        lattice: &Lattice,
        kernel: &QuinticSpline,
        positions: &[[f64; 3]],
    ) -> (Laplacian, Vec<f64>) {
        let neighbors = neighbors::search(lattice, positions, kernel.support_radius());
        let v0 = lattice.particle_volume();
        let mut volume = vec![v0; lattice.len()];
        if !lattice.fully_periodic() {
            // Free surfaces: volumes from the Shepard density (Eqs. 9–10), uniform masses ρ0 V0.
            let mass = vec![v0; lattice.len()];
            let rho = operators::shepard_density(&neighbors, kernel, &mass, &volume);
            for (v, (m, r)) in volume.iter_mut().zip(mass.iter().zip(&rho)) {
                *v = m / r;
            }
        }
        let matrix = operators::assemble_laplacian(&neighbors, kernel, &volume, None);
        let periodic_x = (lattice.dim() == 2 && lattice.is_periodic(0))
            .then_some([lattice.counts[0], lattice.counts[1]]);
        (Laplacian::new(matrix, periodic_x), volume)
    }

    /// The neighbour lists, searched again: the scene keeps only its operator.
    pub fn neighbor_list(&self) -> NeighborList {
        neighbors::search(&self.lattice, &self.positions, self.kernel.support_radius())
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Whether the particles are the box's lattice with Brookshaw's operator (see
    /// [`SceneConfig::lattice_scene`]).
    pub fn on_lattice(&self) -> bool {
        self.config.lattice_scene()
    }

    /// `fields` (one value a particle each) interpolated onto `grid`, a grid over the box.
    pub fn image(&self, fields: &[&[f64]], grid: &crate::io::ImageGrid) -> ShepardImage {
        let l = &self.lattice;
        let lengths: Vec<f64> = (0..l.dim()).map(|a| l.box_length(a)).collect();
        let periodic: Vec<bool> = (0..l.dim()).map(|a| l.is_periodic(a)).collect();
        shepard_image(
            &self.positions,
            &self.volume,
            fields,
            grid,
            &lengths,
            &periodic,
            &*self.kernel,
        )
    }

    /// Particle i's distance from the box's centre in the plane of the first two axes.
    pub(crate) fn radius_of(&self, i: usize) -> f64 {
        let c = self.config.domain.centre();
        let x = self.positions[i];
        ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2)).sqrt()
    }

    /// The particles, for matching a file's rows to them.
    pub fn sites(&self) -> Sites<'_> {
        if self.on_lattice() {
            Sites::Lattice(&self.lattice)
        } else {
            Sites::points(&self.lattice, &self.positions)
        }
    }
}

impl Scene {
    /// The particles, operators and model of a binary scene; a ternary one is a [`TernaryScene`].
    pub fn build(config: SceneConfig) -> Result<Scene> {
        let ModelConfig::Binary(model) = &config.model else {
            return Err(bad_input!(
                "key `model.free_energy` = \"flory_huggins_ternary\": a ternary scene where a binary one is needed"
            ));
        };
        let (free_energy, kappa, mobility_law) =
            (model.free_energy.boxed(), model.kappa, model.mobility);
        crate::memory::check(&config)?;
        Ok(Scene {
            particles: Particles::build(config)?,
            free_energy,
            kappa,
            mobility: mobility_law.reference(),
            mobility_law,
        })
    }

    /// The operator `L_M` of a variable mobility, or `None` when M is constant (then `M L`).
    pub fn mobility_operator(&self) -> Option<operators::MobilityLaplacian<'_>> {
        (!self.mobility_law.is_constant())
            .then(|| operators::MobilityLaplacian::new(&self.laplacian))
    }

    /// The field at t = 0 (reads the initial file, whose errors name the line).
    pub fn initial_field(&self) -> Result<Vec<f64>> {
        let noisy = |amp: &dyn Fn(usize) -> f64, seed: u64, c0: &dyn Fn(usize) -> f64| {
            noisy_field(self.len(), 1, amp, seed, &|i, _| c0(i))
        };
        Ok(match &self.config.initial {
            InitialConfig::UniformNoise(u) => noisy(&|_| u.amplitude, u.seed, &|_| u.c0),
            InitialConfig::Layers(l) => {
                // Bands run along the last axis: y in 2D, z in 3D.
                let up = self.lattice.dim() - 1;
                let band = |i: usize| l.band_at(self.positions[i][up]);
                noisy(
                    &|i| band(i).amplitude.unwrap_or(l.amplitude),
                    l.seed,
                    &|i| band(i).c0,
                )
            }
            InitialConfig::File(f) => {
                read_field_csv(&f.path, &self.sites(), self.free_energy.is_logarithmic())?
            }
            InitialConfig::Rings(g) => {
                let ring = |i: usize| &g.rings[g.index_at(self.radius_of(i))];
                noisy(
                    &|i| ring(i).amplitude.unwrap_or(g.amplitude),
                    g.seed,
                    &|i| ring(i).c0,
                )
            }
            InitialConfig::TernaryUniformNoise(_)
            | InitialConfig::TernaryLayers(_)
            | InitialConfig::TernaryRings(_) => {
                return Err(bad_input!(
                    "key `initial.phi`: a ternary start given to a binary scene; give `initial.c0`"
                ))
            }
        })
    }
}

/// `fields` fields of `n` particles one after the other, each value its nominal one plus uniform
/// noise in [−amp, amp] (`amp` of the particle): one draw per particle and field in index order
/// (particle-major), so a layered and a uniform field share their noise.
fn noisy_field(
    n: usize,
    fields: usize,
    amp: &dyn Fn(usize) -> f64,
    seed: u64,
    nominal: &dyn Fn(usize, usize) -> f64,
) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = vec![0.0; n * fields];
    for i in 0..n {
        let amp = amp(i);
        for f in 0..fields {
            let noise = if amp > 0.0 {
                rng.gen_range(-amp..=amp)
            } else {
                0.0
            };
            out[f * n + i] = nominal(i, f) + noise;
        }
    }
    out
}

impl TernaryScene {
    /// The particles, operators and model of a ternary scene.
    pub fn build(config: SceneConfig) -> Result<TernaryScene> {
        let ModelConfig::Ternary(model) = &config.model else {
            return Err(bad_input!(
                "key `model.free_energy`: a binary scene where a ternary one (\"flory_huggins_ternary\") is needed"
            ));
        };
        let (free_energy, kappa, mobility, noise) = (
            model.free_energy.clone(),
            [model.kappa_p, model.kappa_n],
            model.mobility,
            model.noise,
        );
        crate::memory::check(&config)?;
        Ok(TernaryScene {
            particles: Particles::build(config)?,
            free_energy,
            kappa,
            mobility,
            noise,
        })
    }

    /// The fields at t = 0, (φ_P, φ_N) one after the other (length 2N).
    pub fn initial_field(&self) -> Result<Vec<f64>> {
        let n = self.len();
        Ok(match &self.config.initial {
            InitialConfig::TernaryUniformNoise(u) => {
                noisy_field(n, 2, &|_| u.amplitude, u.seed, &|_, f| u.phi[f])
            }
            InitialConfig::TernaryLayers(l) => {
                // Bands run along the last axis, as for the binary layers.
                let up = self.lattice.dim() - 1;
                let band = |i: usize| l.band_index(self.positions[i][up]);
                noisy_field(n, 2, &|i| l.amplitude_of(band(i)), l.seed, &|i, f| {
                    l.layers[band(i)].phi[f]
                })
            }
            InitialConfig::TernaryRings(g) => {
                let ring = |i: usize| g.index_at(self.radius_of(i));
                noisy_field(
                    n,
                    2,
                    &|i| g.rings[ring(i)].amplitude.unwrap_or(g.amplitude),
                    g.seed,
                    &|i, f| g.rings[ring(i)].phi[f],
                )
            }
            InitialConfig::File(f) => read_ternary_csv(&f.path, &self.sites())?.concat(),
            InitialConfig::UniformNoise(_) | InitialConfig::Layers(_) | InitialConfig::Rings(_) => {
                return Err(bad_input!(
                    "key `initial.c0`: a binary start given to a ternary scene; give `initial.phi = [φ_P, φ_N]`"
                ))
            }
        })
    }
}

/// The particles a file's rows are matched to: lattice sites by their index arithmetic, any
/// other set through a cell list.
pub enum Sites<'a> {
    Lattice(&'a Lattice),
    Points {
        lattice: &'a Lattice,
        positions: &'a [[f64; 3]],
        locator: Locator,
    },
}

impl<'a> Sites<'a> {
    /// The particles at `positions` in the box `lattice`.
    pub fn points(lattice: &'a Lattice, positions: &'a [[f64; 3]]) -> Sites<'a> {
        Sites::Points {
            lattice,
            positions,
            locator: Locator::new(lattice, positions),
        }
    }

    fn lattice(&self) -> &Lattice {
        match self {
            Sites::Lattice(l) | Sites::Points { lattice: l, .. } => l,
        }
    }

    fn len(&self) -> usize {
        match self {
            Sites::Lattice(l) => l.len(),
            Sites::Points { positions, .. } => positions.len(),
        }
    }

    fn position(&self, i: usize) -> [f64; 3] {
        match self {
            Sites::Lattice(l) => l.position(i),
            Sites::Points { positions, .. } => positions[i],
        }
    }

    /// The particle at `x` (within 1e-6 spacing), or why there is none.
    fn index_of(&self, x: &[f64]) -> std::result::Result<usize, String> {
        let l = self.lattice();
        match self {
            Sites::Lattice(_) => {
                let (mut flat, mut stride) = (0usize, 1usize);
                for (a, xa) in x.iter().enumerate() {
                    let s = xa / l.spacing - 0.5;
                    let idx = s.round();
                    if (s - idx).abs() > 1e-6 || idx < 0.0 || idx >= l.counts[a] as f64 {
                        return Err(format!(
                            "matches no particle (particles sit at (i + 0.5)·{} within the box)",
                            l.spacing
                        ));
                    }
                    flat += idx as usize * stride;
                    stride *= l.counts[a];
                }
                Ok(flat)
            }
            Sites::Points {
                positions, locator, ..
            } => {
                let mut p = [0.0; 3];
                p[..x.len()].copy_from_slice(x);
                locator
                    .within(l, positions, &p, 1e-6 * l.spacing, |_| true)
                    .ok_or_else(|| {
                        "matches no particle of the scene's set (within 1e-6 spacing)".to_string()
                    })
            }
        }
    }
}

/// A field from a CSV with header `x,y,c` (3D: `x,y,z,c`), one row per particle in any order,
/// matched to the particles by position within 1e-6 spacing.
pub fn read_field_csv(path: &Path, sites: &Sites, log: bool) -> Result<Vec<f64>> {
    let check = |v: &[f64]| {
        (log && !(v[0] > 0.0 && v[0] < 1.0)).then(|| {
            format!(
                "c = {} lies outside (0, 1), where the logarithmic free energy is defined",
                v[0]
            )
        })
    };
    let mut fields = read_fields_csv(path, sites, &["c"], &check)?;
    Ok(fields.remove(0))
}

/// The ternary fields (φ_P, φ_N) from a CSV with header `x,y,phi_p,phi_n` (3D: `x,y,z,…`), each
/// row strictly inside the simplex, matched to the particles as [`read_field_csv`] does.
pub fn read_ternary_csv(path: &Path, sites: &Sites) -> Result<[Vec<f64>; 2]> {
    let check = |v: &[f64]| {
        let s = 1.0 - v[0] - v[1];
        (!(v[0] > 0.0 && v[1] > 0.0 && s > 0.0)).then(|| {
            format!(
                "phi_p = {}, phi_n = {} (phi_s = {s}) lie outside the simplex (each fraction must be > 0), where the logarithmic free energy is defined",
                v[0], v[1]
            )
        })
    };
    let mut fields = read_fields_csv(path, sites, &["phi_p", "phi_n"], &check)?;
    let n = fields.remove(1);
    Ok([fields.remove(0), n])
}

/// Fields from a CSV with header `x,y,` (3D: `x,y,z,`) and `columns`, one row per particle in any
/// order, matched to the particles by position within 1e-6 spacing. `check` refuses a row's values
/// with a reason.
fn read_fields_csv(
    path: &Path,
    sites: &Sites,
    columns: &[&str],
    check: &dyn Fn(&[f64]) -> Option<String>,
) -> Result<Vec<Vec<f64>>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad_input!("key `initial.path`: cannot read {}: {e}", path.display()))?;
    let name = path.display();
    let dim = sites.lattice().dim();
    let axes = &["x", "y", "z"][..dim];
    let expected = format!("{},{}", axes.join(","), columns.join(","));
    let width = dim + columns.len();
    // A position as the file gives it, `(x, y)` or `(x, y, z)`.
    let at = |p: &[f64]| {
        let shown: Vec<String> = p[..dim].iter().map(f64::to_string).collect();
        format!("({})", shown.join(", "))
    };
    let mut lines = text.lines().enumerate();
    let header: Vec<String> = match lines.next() {
        Some((_, h)) => h.split(',').map(|s| s.trim().to_string()).collect(),
        None => {
            return Err(bad_input!(
                "{name}: empty file; expected a header line `{expected}`"
            ))
        }
    };
    if header.join(",") != expected {
        return Err(bad_input!(
            "{name}, line 1: header is `{}`; expected `{expected}`",
            header.join(",")
        ));
    }
    let mut fields = vec![vec![f64::NAN; sites.len()]; columns.len()];
    let mut seen = vec![0usize; sites.len()];
    for (k, line) in lines {
        let no = k + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        if cols.len() != width {
            return Err(bad_input!(
                "{name}, line {no}: {} columns; expected {width} ({expected})",
                cols.len()
            ));
        }
        let mut v = vec![0.0; width];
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
        if let Some(why) = check(&v[dim..]) {
            return Err(bad_input!("{name}, line {no}: {why}"));
        }
        let flat = sites
            .index_of(&v[..dim])
            .map_err(|why| bad_input!("{name}, line {no}: position {} {why}", at(&v)))?;
        if seen[flat] > 0 {
            return Err(bad_input!(
                "{name}, line {no}: particle at {} already given on line {}",
                at(&v),
                seen[flat]
            ));
        }
        seen[flat] = no;
        for (f, &x) in fields.iter_mut().zip(&v[dim..]) {
            f[flat] = x;
        }
    }
    let missing = seen.iter().filter(|&&s| s == 0).count();
    if missing > 0 {
        let first = seen.iter().position(|&s| s == 0).expect("some missing");
        let p = sites.position(first);
        return Err(bad_input!(
            "{name}: {missing} of {} particles missing (truncated file?), the first at {}",
            sites.len(),
            at(&p)
        ));
    }
    Ok(fields)
}
