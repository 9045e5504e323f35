//! The explicit stability limit and the linear stability of the homogeneous mixture, both from
//! the discrete operator itself rather than from continuum theory (`sphch check` reports them).

use crate::model::{FreeEnergy, PhaseDiagram};
use crate::operators::Stencil;
use crate::scene::Scene;
use std::f64::consts::PI;

/// Most negative eigenvalue of the unit-property Laplacian. Periodic lattices (2D or 3D): the
/// minimum of the symbol over the lattice's own wavenumbers (exact; λ(−k) = λ(k), so half of
/// each axis suffices). Otherwise: power iteration on the matrix.
pub(crate) fn lambda_min(scene: &Scene) -> f64 {
    let l = &scene.lattice;
    if l.fully_periodic() {
        let n = |a: usize| if a < l.dim() { l.counts[a] } else { 1 };
        let k = |a: usize, m: usize| {
            if a < l.dim() {
                2.0 * PI * m as f64 / l.box_length(a)
            } else {
                0.0
            }
        };
        let mut min = 0.0f64;
        for mz in 0..=n(2) / 2 {
            for my in 0..=n(1) / 2 {
                for mx in 0..=n(0) / 2 {
                    min = min.min(scene.stencil.symbol([k(0, mx), k(1, my), k(2, mz)]));
                }
            }
        }
        return min;
    }
    let n = scene.len();
    let mut x: Vec<f64> = (0..n)
        .map(|i| if i % 2 == 0 { 1.0 } else { -0.7 } + (i % 7) as f64 * 0.01)
        .collect();
    let mut y = vec![0.0; n];
    let mut est = 0.0;
    for _ in 0..300 {
        scene.laplacian.apply(&x, &mut y);
        let norm = y.iter().map(|v| v * v).sum::<f64>().sqrt();
        let xn = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        est = norm / xn;
        for (a, b) in x.iter_mut().zip(&y) {
            *a = b / norm;
        }
    }
    -est * 1.02 // power iteration approaches from below; keep a small margin
}

/// The largest f0'' a run will meet: at the binodal compositions, where the phases end up
/// (and at the initial range, if that is beyond them).
pub(crate) fn max_curvature(fe: &dyn FreeEnergy, c_range: (f64, f64)) -> f64 {
    let mut m = fe.d2f(c_range.0).max(fe.d2f(c_range.1));
    if let Some(pd) = PhaseDiagram::of(fe) {
        m = m.max(fe.d2f(pd.binodal.0)).max(fe.d2f(pd.binodal.1));
    }
    m
}

/// Forward Euler on `dc/dt = M L (f0' − κ L c)` is stable while `Δt < 2 / (M |λ_min| (κ|λ_min| + f0''_max))`.
pub(crate) fn explicit_limit_from(lambda_min: f64, kappa: f64, mobility: f64, f2_max: f64) -> f64 {
    let a = lambda_min.abs();
    2.0 / (mobility * a * (kappa * a + f2_max.max(0.0)))
}

pub(crate) fn explicit_limit(scene: &Scene) -> f64 {
    let range = initial_range(scene);
    explicit_limit_from(
        lambda_min(scene),
        scene.kappa,
        scene.mobility,
        max_curvature(&*scene.free_energy, range),
    )
}

/// The range of the initial field, without reading an initial file twice.
fn initial_range(scene: &Scene) -> (f64, f64) {
    match &scene.config.initial {
        crate::config::InitialConfig::UniformNoise(u) => (u.c0 - u.amplitude, u.c0 + u.amplitude),
        _ => scene
            .initial_field()
            .map(|c| {
                c.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                        (lo.min(v), hi.max(v))
                    })
            })
            .unwrap_or((0.5, 0.5)),
    }
}

/// Linear stability of the homogeneous state c0 under the discrete operator: a Fourier mode grows
/// at `σ(k) = M λ(k) (f0''(c0) − κ λ(k))`.
#[derive(Clone, Debug)]
pub struct LinearStability {
    /// Growing wavenumbers along x: (k_low, k_high), or None if c0 is stable.
    pub band: Option<(f64, f64)>,
    pub k_fastest: f64,
    pub sigma_fastest: f64,
    /// Growth rates at the grid scale, k = (π, 0, 0)/L0, (π, π, 0)/L0 and, in 3D, (π, π, π)/L0
    /// (NaN in 2D).
    pub sigma_grid: [f64; 3],
}

pub(crate) fn growth_rate(
    stencil: &Stencil,
    f2: f64,
    kappa: f64,
    mobility: f64,
    k: [f64; 3],
) -> f64 {
    let l = stencil.symbol(k);
    mobility * l * (f2 - kappa * l)
}

pub(crate) fn linear_stability(
    stencil: &Stencil,
    f2: f64,
    kappa: f64,
    mobility: f64,
    spacing: f64,
    dim: usize,
) -> LinearStability {
    let n = 20_000;
    let kmax = PI / spacing;
    let (mut band, mut best) = (None::<(f64, f64)>, (0.0, f64::NEG_INFINITY));
    for i in 1..=n {
        let k = kmax * i as f64 / n as f64;
        let s = growth_rate(stencil, f2, kappa, mobility, [k, 0.0, 0.0]);
        if s > 0.0 {
            band = Some(band.map_or((k, k), |(lo, _)| (lo, k)));
        }
        if s > best.1 {
            best = (k, s);
        }
    }
    LinearStability {
        band,
        k_fastest: best.0,
        sigma_fastest: best.1,
        sigma_grid: [
            growth_rate(stencil, f2, kappa, mobility, [kmax, 0.0, 0.0]),
            growth_rate(stencil, f2, kappa, mobility, [kmax, kmax, 0.0]),
            if dim == 3 {
                growth_rate(stencil, f2, kappa, mobility, [kmax; 3])
            } else {
                f64::NAN
            },
        ],
    }
}
