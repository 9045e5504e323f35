//! The quantities recorded in timeseries.csv: the discrete free energy, mass and interface size
//! (the iso-line's length in 2D, the isosurface's area in 3D).

use crate::analysis::interface::contour_length;
use crate::analysis::isosurface::isosurface_area;
use crate::model::Composition;
use crate::scene::{Scene, TernaryScene};
use rayon::prelude::*;

/// The discrete free energy whose variational derivative is μ:
/// `E = Σ_i V_i f0(c_i) − (κ/2) Σ_i V_i c_i (L c)_i`; `lc` is scratch.
/// Summed over fixed chunks in parallel and then in chunk order: a plain parallel sum splits where
/// work stealing happens to, so two identical runs (or a resumed one) would differ in the last bit.
pub fn energy(scene: &Scene, c: &[f64], lc: &mut [f64]) -> f64 {
    scene.laplacian.apply(c, lc);
    let fe = &*scene.free_energy;
    let half_kappa = 0.5 * scene.kappa;
    const CHUNK: usize = 4096;
    let partial: Vec<f64> = c
        .par_chunks(CHUNK)
        .zip(lc.par_chunks(CHUNK))
        .zip(scene.volume.par_chunks(CHUNK))
        .map(|((c, lc), v)| {
            c.iter()
                .zip(lc)
                .zip(v)
                .map(|((&c, &lc), &v)| v * (fe.f(c) - half_kappa * c * lc))
                .sum::<f64>()
        })
        .collect();
    partial.iter().sum()
}

/// `Σ_i V_i c_i`, summed in a fixed order so repeated runs agree bitwise.
pub fn mass(scene: &Scene, c: &[f64]) -> f64 {
    c.iter().zip(&scene.volume).map(|(c, v)| c * v).sum()
}

/// The interface size of c at `level`, the `interface` column: in 2D the length of the iso-line
/// (marching squares), in 3D the area of the isosurface (marching tetrahedra). Both are totals
/// over the box, not per area or volume, so a 3D column compares with a 2D one as area with
/// length; divide by the box volume for the interface density. The name is kept from when only
/// 2D was measured.
pub(crate) fn interface_length(scene: &Scene, c: &[f64], level: f64) -> f64 {
    let l = &scene.lattice;
    // Particles off the lattice: the iso-line of their image on the box's grid.
    let image;
    let c = if scene.on_lattice() {
        c
    } else {
        let grid = crate::io::ImageGrid::lattice(&l.counts, l.spacing);
        image = scene.image(&[c], &grid);
        &image.fields[0]
    };
    match l.dim() {
        2 => contour_length(
            c,
            l.counts[0],
            l.counts[1],
            l.spacing,
            [l.is_periodic(0), l.is_periodic(1)],
            level,
        ),
        3 => isosurface_area(
            c,
            [l.counts[0], l.counts[1], l.counts[2]],
            l.spacing,
            [l.is_periodic(0), l.is_periodic(1), l.is_periodic(2)],
            level,
        ),
        _ => f64::NAN,
    }
}

/// The ternary model's discrete free energy (the variational derivatives are the exchange
/// potentials): `E = Σ_i V_i [f(φ_i) − (κ_P/2) φ_P,i (L φ_P)_i − (κ_N/2) φ_N,i (L φ_N)_i]` for the
/// 2N vector `phi`; `lphi` (2N) scratch. Summed in a fixed order.
pub fn ternary_energy(scene: &TernaryScene, phi: &[f64], lphi: &mut [f64]) -> f64 {
    let n = scene.len();
    scene.laplacian.apply(&phi[..n], &mut lphi[..n]);
    scene.laplacian.apply(&phi[n..], &mut lphi[n..]);
    let [kp, kn] = scene.kappa;
    (0..n)
        .map(|i| {
            let f = scene
                .free_energy
                .f_at(&Composition::from_pn([phi[i], phi[n + i]]));
            scene.volume[i]
                * (f - 0.5 * kp * phi[i] * lphi[i] - 0.5 * kn * phi[n + i] * lphi[n + i])
        })
        .sum()
}

/// The exchange potentials (μ_P, μ_N) = f'(φ) − κ L φ of the 2N vector `phi` into `mu` (2N);
/// `lphi` (2N) scratch.
pub fn ternary_potentials(scene: &TernaryScene, phi: &[f64], lphi: &mut [f64], mu: &mut [f64]) {
    let n = scene.len();
    scene.laplacian.apply(&phi[..n], &mut lphi[..n]);
    scene.laplacian.apply(&phi[n..], &mut lphi[n..]);
    for i in 0..n {
        let m = scene
            .free_energy
            .mu_at(&Composition::from_pn([phi[i], phi[n + i]]));
        mu[i] = m[0] - scene.kappa[0] * lphi[i];
        mu[n + i] = m[1] - scene.kappa[1] * lphi[n + i];
    }
}
