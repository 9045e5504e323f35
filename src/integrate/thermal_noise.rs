//! Thermal fluctuations of the ternary model (Cahn–Hilliard–Cook): the conserved noise
//! ∂φ/∂t = ∇·(M∇μ) + ∇·(√(2ε M) ζ), ζ white in space and time, whose stationary distribution is
//! ∝ exp(−F/ε). With F in units of kBT per site volume v, ε is v in the units of the particle
//! volume (ε = 0 is the mean-field model the rest of the code solves).
//!
//! **On the particles.** The deterministic flux is `dφ/dt = L_M μ` with V L_M symmetric and
//! negative semi-definite: `⟨u, L_M u⟩_V = −Σ_{i<j} a_ij ū·M̄_ij ū` over the pairs, a_ij = V_i L_ij
//! and ū = u_i − u_j. The noise gives every pair its own random flux f_ij = √(2ε Δt a_ij) C_ij ζ_ij,
//! C_ij C_ijᵀ = M̄_ij (the pair mean of M, as in Eq. 17), ζ_ij ~ N(0, I₂), taken from i and given to
//! j: ξ_i += f_ij / V_i, ξ_j −= f_ij / V_j. Then Σ V ξ = 0 (each pair moves mass, none is made) and
//! Var⟨u, ξ⟩_V = −2ε Δt ⟨u, L_M u⟩_V: the fluctuation–dissipation balance of the discrete operator,
//! so the stationary covariance is ε (V(H − K L))⁻¹ whatever M.
//!
//! **In time.** The increment of a step of length Δt enters its right-hand side,
//! (φ − φⁿ − ξ)/Δt = L_M μ(φ), with M at φⁿ (Itô): the entropy stays implicit, so every fraction
//! stays inside the simplex however large ξ. Fixed steps of order 1 only: a step-doubling error
//! estimate would measure the noise, not the error, and BDF2's weights change its variance.
//!
//! **The dilute cap** (`model.noise_cap` = k > 0). One step's increment of a fraction s at a
//! particle has the variance σ_s² ≈ 2εΔt M_ss Σ_j L_ij, and for a small fraction M_ss ∝ φ_s, so
//! σ_s/φ_s grows as √(Δt/φ_s). In a polymer-lean bath (m_P = 0.03, ε = 1e-4, Δt = 8) σ_P is about
//! 0.15 φ_P at φ_P = 6e-3 and 1.1 φ_P at 1e-4. Each step then pushes some particles' right-hand
//! side below 0. The implicit entropy brings them back inside the simplex, but Newton needs
//! several damped iterations for each (about 12 a step on the films of results/nips against 7
//! with k = 3), and single particles' φ_P fall to 1e-20 (the noiseless bath keeps 1e-4). With a
//! cap every pair's flux is scaled by min(α_i, α_j), α_i = min(1, φ_s,i/(k σ_s,i)) over the three
//! fractions s, σ_s,i the uncapped standard deviation of ξ_s,i, so no fraction's one-step noise is
//! wider than 1/k of it. Where it binds depends on Δt and the mobility, not on the fraction alone:
//! at Δt = 16 it thins the bath's polymer and solvent noise, and, while φ_N < 0.075, the
//! non-solvent noise of a film that starts at φ_N = 0.01. The balance above holds only where α = 1
//! at a particle and at all its neighbours; elsewhere the noise is weaker, and since its strength
//! depends on φ with no matching drift, the stationary state there is not exp(−F/ε). (A
//! backward-Euler step with Δt far beyond a grid mode's relaxation time already keeps about
//! 2/(λΔt) of that mode's Gibbs variance, so the grid-scale fluctuations the cap touches most are
//! already far below it.) Each pair's flux keeps its sign symmetry and its two ends, so the
//! increment's mean is still 0 and it moves no mass.
//!
//! **Reproducible.** Step k draws from its own ChaCha8 stream (the seed, stream k), so a resumed
//! run draws what the uninterrupted one would have, and a retried step (Newton failed) redraws
//! the same ζ scaled to its new Δt.

use crate::config::ThermalNoiseConfig;
use crate::model::Composition;
use crate::scene::TernaryScene;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// A pair (i, j, V_i L_ij) of the operator.
type Pair = (u32, u32, f64);

/// The pairs of the operator and the scratch of one draw (allocated once).
pub(crate) struct ThermalNoise {
    params: ThermalNoiseConfig,
    /// (i, j, V_i L_ij) for every pair i < j with a positive weight.
    pairs: Vec<Pair>,
    inv_volume: Vec<f64>,
    /// M_PP, M_PN, M_NN at each particle.
    mobility: Vec<[f64; 3]>,
    /// With a cap (else empty): the uncapped variances of ξ_P, ξ_N, ξ_S at each particle.
    variance: Vec<[f64; 3]>,
    /// The cap's α at each particle (1 without a cap).
    alpha: Vec<f64>,
    /// Each pair's fluxes of φ_P and φ_N in the current draw.
    fluxes: Vec<[f64; 2]>,
    /// The pairs at each particle, in the order of `pairs` (2k for pair k's first particle,
    /// 2k + 1 for its second): particle p's from `incident_offsets[p]`. Sums over them in this
    /// order add what a loop over the pairs would add at p, in its order, so the per-particle
    /// sums run in parallel with the sequential loop's round-off.
    incident_offsets: Vec<u32>,
    incident: Vec<u32>,
}

/// Pairs per task of the normal draws. Each pair takes four 32-bit words of its step's stream
/// (two `f64`s of 64 bits), so a task seeks to word 4 × its first pair and draws what the
/// sequential stream would.
const DRAW_CHUNK: usize = 1 << 14;

impl ThermalNoise {
    pub(crate) fn new(scene: &TernaryScene, params: ThermalNoiseConfig) -> Self {
        let m = scene.laplacian.matrix();
        let (offsets, cols, vals) = (m.row_offsets(), m.col_indices(), m.values());
        let v = &scene.volume;
        let mut pairs = Vec::with_capacity(m.nnz() / 2);
        for i in 0..m.nrows() {
            for p in offsets[i]..offsets[i + 1] {
                let (j, a) = (cols[p], v[i] * vals[p]);
                if j > i && a > 0.0 {
                    pairs.push((i as u32, j as u32, a));
                }
            }
        }
        let n = m.nrows();
        let mut incident_offsets = vec![0u32; n + 1];
        for &(i, j, _) in &pairs {
            incident_offsets[i as usize + 1] += 1;
            incident_offsets[j as usize + 1] += 1;
        }
        for p in 0..n {
            incident_offsets[p + 1] += incident_offsets[p];
        }
        let mut fill = incident_offsets.clone();
        let mut incident = vec![0u32; 2 * pairs.len()];
        for (k, &(i, j, _)) in pairs.iter().enumerate() {
            for (p, end) in [(i, 0), (j, 1)] {
                let at = &mut fill[p as usize];
                incident[*at as usize] = 2 * k as u32 + end;
                *at += 1;
            }
        }
        ThermalNoise {
            incident_offsets,
            incident,
            params,
            inv_volume: v.iter().map(|v| 1.0 / v).collect(),
            mobility: vec![[0.0; 3]; n],
            variance: vec![[0.0; 3]; if params.cap > 0.0 { n } else { 0 }],
            alpha: vec![1.0; n],
            fluxes: vec![[0.0; 2]; pairs.len()],
            pairs,
        }
    }

    /// The increment ξ (2N: φ_P then φ_N) of step number `step`, of length `dt`, from φ (2N).
    pub(crate) fn draw(
        &mut self,
        scene: &TernaryScene,
        phi: &[f64],
        step: u64,
        dt: f64,
        xi: &mut [f64],
    ) {
        let n = scene.len();
        self.mobility.par_iter_mut().enumerate().for_each(|(i, m)| {
            let mm = scene
                .mobility
                .at(&Composition::from_pn([phi[i], phi[n + i]]));
            *m = [mm[0][0], mm[0][1], mm[1][1]];
        });
        let scale = 2.0 * self.params.strength * dt;
        if self.params.cap > 0.0 {
            self.cap_factors(phi, scale);
        }
        // Each pair's ζ and fluxes in parallel tasks, then their sums into ξ at each particle.
        let seed = self.params.seed;
        let mut fluxes = std::mem::take(&mut self.fluxes);
        let this = &*self;
        let draw_task = |(k, (f, pairs)): (usize, (&mut [[f64; 2]], &[Pair]))| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(step);
            rng.set_word_pos(4 * (k * DRAW_CHUNK) as u128);
            for (f, &(i, j, a)) in f.iter_mut().zip(pairs) {
                let [z1, z2] = standard_normal_pair(&mut rng);
                let (i, j) = (i as usize, j as usize);
                let c = cholesky(this.pair_mobility(i, j));
                let s = (scale * a).sqrt() * this.alpha[i].min(this.alpha[j]);
                *f = [s * c[0] * z1, s * (c[1] * z1 + c[2] * z2)];
            }
        };
        fluxes
            .par_chunks_mut(DRAW_CHUNK)
            .zip(self.pairs.par_chunks(DRAW_CHUNK))
            .enumerate()
            .for_each(draw_task);
        let (xi_p, xi_n) = xi.split_at_mut(n);
        xi_p.par_iter_mut()
            .zip(xi_n)
            .enumerate()
            .with_min_len(1 << 12)
            .for_each(|(p, (xp, xn))| {
                let w = self.inv_volume[p];
                let (mut sp, mut sn) = (0.0, 0.0);
                for &e in self.incident_at(p) {
                    let [fp, fn_] = fluxes[e as usize / 2];
                    if e % 2 == 0 {
                        sp += fp * w;
                        sn += fn_ * w;
                    } else {
                        sp -= fp * w;
                        sn -= fn_ * w;
                    }
                }
                (*xp, *xn) = (sp, sn);
            });
        self.fluxes = fluxes;
    }

    /// The pairs at particle p (`incident`).
    fn incident_at(&self, p: usize) -> &[u32] {
        let (a, b) = (self.incident_offsets[p], self.incident_offsets[p + 1]);
        &self.incident[a as usize..b as usize]
    }

    /// The pair mean of M_PP, M_PN, M_NN.
    fn pair_mobility(&self, i: usize, j: usize) -> [f64; 3] {
        let (mi, mj) = (self.mobility[i], self.mobility[j]);
        [0, 1, 2].map(|k| 0.5 * (mi[k] + mj[k]))
    }

    /// α of the dilute cap from the uncapped variances of ξ_P, ξ_N and ξ_S = −ξ_P − ξ_N (each
    /// pair adds scale·a_ij·(its variance in M̄_ij)/V² at both its particles).
    fn cap_factors(&mut self, phi: &[f64], scale: f64) {
        let n = self.mobility.len();
        let mut variance = std::mem::take(&mut self.variance);
        let this = &*self;
        variance
            .par_iter_mut()
            .enumerate()
            .with_min_len(1 << 12)
            .for_each(|(p, sum)| {
                let w = this.inv_volume[p] * this.inv_volume[p];
                *sum = [0.0; 3];
                for &e in this.incident_at(p) {
                    let (i, j, a) = this.pairs[e as usize / 2];
                    let m = this.pair_mobility(i as usize, j as usize);
                    let var = [m[0], m[2], m[0] + 2.0 * m[1] + m[2]].map(|x| scale * a * x);
                    for (sum, v) in sum.iter_mut().zip(var) {
                        *sum += v * w;
                    }
                }
            });
        let k = self.params.cap;
        self.alpha
            .par_iter_mut()
            .zip(&variance)
            .enumerate()
            .with_min_len(1 << 12)
            .for_each(|(i, (alpha, var))| {
                let fractions = [phi[i], phi[n + i], 1.0 - phi[i] - phi[n + i]];
                *alpha = 1.0;
                for (v, f) in var.iter().zip(fractions) {
                    let sd = k * v.sqrt();
                    if sd > f {
                        *alpha = alpha.min(f.max(0.0) / sd);
                    }
                }
            });
        self.variance = variance;
    }
}

/// The lower factor [c11, c21, c22] of a symmetric positive semi-definite [m11, m12, m22]; a
/// singular or round-off-negative pivot gives a zero column.
fn cholesky([m11, m12, m22]: [f64; 3]) -> [f64; 3] {
    if m11 > 0.0 {
        let c11 = m11.sqrt();
        let c21 = m12 / c11;
        [c11, c21, (m22 - c21 * c21).max(0.0).sqrt()]
    } else {
        [0.0, 0.0, m22.max(0.0).sqrt()]
    }
}

/// Two independent N(0, 1) values (Box–Muller).
fn standard_normal_pair(rng: &mut ChaCha8Rng) -> [f64; 2] {
    // 1 − U lies in (0, 1], so the logarithm is finite.
    let r = (-2.0 * (1.0 - rng.gen::<f64>()).ln()).sqrt();
    let (s, c) = sin_cos_turns(rng.gen::<f64>());
    [r * c, r * s]
}

/// Taylor coefficients of sin x / x and cos x in x², to x¹⁴/15! and x¹⁶/16!: for |x| ≤ π/4
/// the first terms left out, x¹⁶/17! and x¹⁸/18!, are below 6e-17 of the value.
const SIN_TAYLOR: [f64; 8] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362880.0,
    -1.0 / 39916800.0,
    1.0 / 6227020800.0,
    -1.0 / 1307674368000.0,
];
const COS_TAYLOR: [f64; 9] = [
    1.0,
    -0.5,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40320.0,
    -1.0 / 3628800.0,
    1.0 / 479001600.0,
    -1.0 / 87178291200.0,
    1.0 / 20922789888000.0,
];

/// (sin 2πu, cos 2πu) for u in [0, 1]: 2πu = qπ/2 + x with q the nearest quarter turn, 4u − q
/// exact (u a multiple of 2⁻⁵³, as the generator's are), so only |x| ≤ π/4 reaches the
/// polynomials, and q picks the quadrant by a swap and the signs' bits. The library's
/// `sin_cos` was 6.5 % of a noisy NIPS run's CPU time; this agrees with it to its rounding.
fn sin_cos_turns(u: f64) -> (f64, f64) {
    let t = 4.0 * u;
    let q = t.round();
    let x = (t - q) * std::f64::consts::FRAC_PI_2;
    let x2 = x * x;
    let horner = |c: &[f64]| c.iter().rev().fold(0.0, |acc, &k| acc * x2 + k);
    let (s, c) = (x * horner(&SIN_TAYLOR), horner(&COS_TAYLOR));
    let q = q as u64;
    let (a, b) = if q & 1 == 0 { (s, c) } else { (c, s) };
    // sin is negative in quadrants 2 and 3, cos in 1 and 2: the sign bit from q's second bit.
    let sign = |v: f64, k: u64| f64::from_bits(v.to_bits() ^ ((k & 2) << 62));
    (sign(a, q), sign(b, q + 1))
}

#[cfg(test)]
mod tests {
    use super::{cholesky, sin_cos_turns, ThermalNoise};
    use crate::config::ThermalNoiseConfig;
    use crate::model::Composition;
    use crate::operators::MobilityLaplacian;
    use crate::scene::TernaryScene;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// configs/ternary-periodic.toml with `sets`, and the composition-dependent mobility of a
    /// slow polymer (`--set` cannot remove the file's constant one).
    fn scene(sets: &[&str]) -> TernaryScene {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ternary-periodic.toml");
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let mut cfg = crate::config::load(Some(&path), &sets).unwrap().scene;
        if let crate::config::ModelConfig::Ternary(model) = &mut cfg.model {
            model.mobility = crate::config::TernaryMobility::Composition { m_p: 0.2, m_n: 1.0 };
        }
        TernaryScene::build(cfg).unwrap()
    }

    fn params(strength: f64, seed: u64, cap: f64) -> ThermalNoiseConfig {
        ThermalNoiseConfig {
            strength,
            seed,
            cap,
        }
    }

    /// A composition field inside the simplex that varies from particle to particle.
    fn field(n: usize) -> Vec<f64> {
        let h = |i: usize, k: u64| {
            let x = (i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ k;
            (x.wrapping_mul(0xbf58_476d_1ce4_e5b9) >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut phi = vec![0.0; 2 * n];
        for i in 0..n {
            phi[i] = 0.05 + 0.5 * h(i, 1);
            phi[n + i] = 0.02 + 0.4 * h(i, 2);
        }
        phi
    }

    /// `−⟨u, L_M u⟩_V` through the solver's own operators: one `MobilityLaplacian` per entry of
    /// M(φ), not the noise's pair loop.
    fn dissipation(s: &TernaryScene, phi: &[f64], u: &[f64]) -> f64 {
        let n = s.len();
        let mut ops = [0, 1, 2].map(|_| MobilityLaplacian::new(&s.laplacian));
        for (k, op) in ops.iter_mut().enumerate() {
            let m: Vec<f64> = (0..n)
                .map(|i| {
                    let m = s.mobility.at(&Composition::from_pn([phi[i], phi[n + i]]));
                    [m[0][0], m[0][1], m[1][1]][k]
                })
                .collect();
            op.refresh(&m, |m| m);
        }
        let (up, un) = u.split_at(n);
        let mut t = vec![0.0; n];
        let mut total = 0.0;
        for (a, b, op) in [(up, up, 0), (up, un, 1), (un, up, 1), (un, un, 2)] {
            ops[op].apply_serial(b, &mut t);
            total += (0..n).map(|i| s.volume[i] * a[i] * t[i]).sum::<f64>();
        }
        -total
    }

    /// The increment balances the operator's dissipation: Var⟨u, ξ⟩_V = −2εΔt⟨u, L_M u⟩_V for
    /// fields u that vary in φ_P, in φ_N and in both, on a periodic box and on a free-surface
    /// film (Shepard volumes), with the composition-dependent M of a slow polymer; and each draw
    /// moves no mass. 4000 draws: the sample variance is within 4.5 standard errors (10 %).
    #[test]
    fn increment_variance_is_the_operator_dissipation() {
        let (eps, dt) = (1e-3, 0.5);
        for geometry in [
            [
                "domain.particles=[12,10]",
                "domain.boundary=[\"periodic\",\"periodic\"]",
            ],
            [
                "domain.particles=[10,12]",
                "domain.boundary=[\"periodic\",\"free_surface\"]",
            ],
        ] {
            let s = scene(&geometry);
            let n = s.len();
            let phi = field(n);
            let mut noise = ThermalNoise::new(&s, params(eps, 7, 0.0));
            let us: Vec<Vec<f64>> = (0..3)
                .map(|k| {
                    (0..2 * n)
                        .map(|j| {
                            let (i, f) = (j % n, j / n);
                            let x = (i % 12) as f64;
                            let wave = (0.7 * x + 0.3 * (i / 12) as f64 + k as f64).sin();
                            match k {
                                0 => wave * (f == 0) as u8 as f64,
                                1 => wave * (f == 1) as u8 as f64,
                                _ => wave * if f == 0 { 1.0 } else { -0.5 },
                            }
                        })
                        .collect()
                })
                .collect();
            let draws = 4000;
            let mut sums = vec![(0.0, 0.0); us.len()];
            let mut xi = vec![0.0; 2 * n];
            let mass_scale: f64 = s.volume.iter().sum();
            for step in 0..draws {
                noise.draw(&s, &phi, step, dt, &mut xi);
                for f in 0..2 {
                    let m: f64 = (0..n).map(|i| s.volume[i] * xi[f * n + i]).sum();
                    assert!(m.abs() < 1e-14 * mass_scale, "mass {m:e} made");
                }
                for (u, sum) in us.iter().zip(&mut sums) {
                    let p: f64 = (0..2 * n).map(|j| s.volume[j % n] * u[j] * xi[j]).sum();
                    sum.0 += p;
                    sum.1 += p * p;
                }
            }
            for (u, (s1, s2)) in us.iter().zip(sums) {
                let mean = s1 / draws as f64;
                let var = s2 / draws as f64 - mean * mean;
                let want = 2.0 * eps * dt * dissipation(&s, &phi, u);
                assert!(want > 0.0);
                assert!(
                    (var / want - 1.0).abs() < 0.1,
                    "{geometry:?}: variance {var:e}, dissipation gives {want:e}"
                );
            }
        }
    }

    /// A step's draw is a function of the seed and the step number alone.
    #[test]
    fn draws_repeat_by_step_and_differ_between_steps() {
        let s = scene(&["domain.particles=[8,8]"]);
        let n = s.len();
        let phi = field(n);
        let (mut a, mut b) = (
            ThermalNoise::new(&s, params(1e-3, 3, 0.0)),
            ThermalNoise::new(&s, params(1e-3, 3, 0.0)),
        );
        let (mut x, mut y, mut z) = (vec![0.0; 2 * n], vec![0.0; 2 * n], vec![0.0; 2 * n]);
        a.draw(&s, &phi, 5, 0.1, &mut x);
        a.draw(&s, &phi, 6, 0.1, &mut z);
        b.draw(&s, &phi, 5, 0.1, &mut y);
        assert_eq!(x, y);
        assert!(x.iter().zip(&z).all(|(p, q)| p != q));
    }

    /// The cap changes nothing where every fraction is many standard deviations from 0. At a
    /// particle dilute in one fraction (φ_P, φ_N or φ_S = 1e-4, its neighbours not dilute) on a
    /// free-surface film (a surface row has fewer pairs), that fraction's standard deviation is
    /// 1/k of it (within 6 % at 3000 draws), where the uncapped noise is more than 3 times wider;
    /// the increment's mean stays 0 and no mass is made.
    #[test]
    fn cap_bounds_the_noise_only_at_dilute_particles() {
        let s = scene(&[
            "domain.particles=[10,12]",
            "domain.boundary=[\"periodic\",\"free_surface\"]",
        ]);
        let n = s.len();
        let (dt, k) = (0.5, 3.0);
        let mut phi = field(n);
        let draw = |eps: f64, cap: f64, phi: &[f64], step: u64| {
            let mut xi = vec![0.0; 2 * n];
            ThermalNoise::new(&s, params(eps, 5, cap)).draw(&s, phi, step, dt, &mut xi);
            xi
        };
        for step in 0..5 {
            assert_eq!(draw(1e-7, k, &phi, step), draw(1e-7, 0.0, &phi, step));
        }
        // (x, y, fraction): more than the support apart, three of them on a surface row.
        let dilute = [
            (1, 0, 0),
            (6, 8, 0),
            (6, 0, 1),
            (1, 11, 1),
            (3, 5, 2),
            (8, 5, 2),
        ];
        let small = 1e-4;
        for &(x, y, f) in &dilute {
            let i = y * 10 + x;
            match f {
                0 => phi[i] = small,
                1 => phi[n + i] = small,
                _ => phi[n + i] = 1.0 - phi[i] - small,
            }
        }
        let fraction = |xi: &[f64], i: usize, f: usize| match f {
            0 => xi[i],
            1 => xi[n + i],
            _ => -xi[i] - xi[n + i],
        };
        let (eps, draws) = (1e-3, 3000);
        let mut capped = ThermalNoise::new(&s, params(eps, 5, k));
        let mut free = ThermalNoise::new(&s, params(eps, 5, 0.0));
        let m = dilute.len();
        let (mut sum, mut sq, mut sq_free) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        let mut xi = vec![0.0; 2 * n];
        let mass_scale: f64 = s.volume.iter().sum();
        for step in 0..draws {
            free.draw(&s, &phi, step, dt, &mut xi);
            for (d, &(x, y, f)) in dilute.iter().enumerate() {
                sq_free[d] += fraction(&xi, y * 10 + x, f).powi(2);
            }
            capped.draw(&s, &phi, step, dt, &mut xi);
            for f in 0..2 {
                let m: f64 = (0..n).map(|i| s.volume[i] * xi[f * n + i]).sum();
                assert!(m.abs() < 1e-14 * mass_scale, "mass {m:e} made");
            }
            for (d, &(x, y, f)) in dilute.iter().enumerate() {
                let v = fraction(&xi, y * 10 + x, f);
                sum[d] += v;
                sq[d] += v * v;
            }
        }
        let d = draws as f64;
        for (j, p) in dilute.iter().enumerate() {
            let (sd, sd_free) = ((sq[j] / d).sqrt(), (sq_free[j] / d).sqrt());
            assert!(sd_free > 3.0 * small / k, "{p:?}: uncapped σ {sd_free:e}");
            let ratio = sd / (small / k);
            assert!((ratio - 1.0).abs() < 0.06, "{p:?}: σ/(φ/k) = {ratio}");
            let mean = sum[j] / d;
            assert!(mean.abs() < 4.0 * sd / d.sqrt(), "{p:?}: mean {mean:e}");
        }
    }

    /// The quadrant-reduced sine and cosine against the library's on 10⁵ uniforms and the
    /// quarter turns: within 1e-15 (the library's own argument 2πu is rounded).
    #[test]
    fn sin_cos_turns_is_the_library_sin_cos() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let edges = [
            0.0,
            0.125,
            0.25,
            0.375,
            0.5,
            0.625,
            0.75,
            0.875,
            1.0 - f64::EPSILON / 2.0,
        ];
        let uniforms = (0..100_000).map(|_| rng.gen::<f64>());
        for u in edges.into_iter().chain(uniforms) {
            let (s, c) = sin_cos_turns(u);
            let (ls, lc) = (std::f64::consts::TAU * u).sin_cos();
            assert!(
                (s - ls).abs() <= 1e-15 && (c - lc).abs() <= 1e-15,
                "u = {u}: ({s}, {c}) against ({ls}, {lc})"
            );
        }
    }

    #[test]
    fn cholesky_factors_semi_definite_matrices() {
        for m in [
            [2.0, 0.5, 1.0],
            [1.0, 1.0, 1.0],
            [0.0, 0.0, 3.0],
            [4.0, -2.0, 5.0],
        ] {
            let c = cholesky(m);
            let back = [c[0] * c[0], c[0] * c[1], c[1] * c[1] + c[2] * c[2]];
            for k in 0..3 {
                assert!((back[k] - m[k]).abs() < 1e-14, "{m:?}: {back:?}");
            }
        }
    }

    /// The draws in parallel tasks are the step's sequential stream: every pair's fluxes are those
    /// of the ζ drawn in order from (seed, stream = step), across several tasks.
    /// The per-particle sums over `incident` are the loop over the pairs, bit for bit: ξ from
    /// the fluxes, and the cap's variances (with a cap that binds at some particles).
    #[test]
    fn particle_sums_are_the_pair_loop() {
        let s = scene(&["domain.particles=[40,40]"]);
        let (n, phi) = (s.len(), field(s.len()));
        let (scale, dt) = (2.0 * 1e-3 * 2.0, 2.0);
        let mut noise = ThermalNoise::new(&s, params(1e-3, 3, 3.0));
        let mut xi = vec![0.0; 2 * n];
        noise.draw(&s, &phi, 2, dt, &mut xi);
        let (mut expected, mut variance) = (vec![0.0; 2 * n], vec![[0.0; 3]; n]);
        for (&(i, j, a), &[fp, fn_]) in noise.pairs.iter().zip(&noise.fluxes) {
            let (i, j) = (i as usize, j as usize);
            let (wi, wj) = (noise.inv_volume[i], noise.inv_volume[j]);
            expected[i] += fp * wi;
            expected[j] -= fp * wj;
            expected[n + i] += fn_ * wi;
            expected[n + j] -= fn_ * wj;
            let m = noise.pair_mobility(i, j);
            let var = [m[0], m[2], m[0] + 2.0 * m[1] + m[2]].map(|x| scale * a * x);
            for p in [i, j] {
                let w = noise.inv_volume[p] * noise.inv_volume[p];
                for (sum, v) in variance[p].iter_mut().zip(var) {
                    *sum += v * w;
                }
            }
        }
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&xi), bits(&expected));
        assert_eq!(
            bits(noise.variance.as_flattened()),
            bits(variance.as_flattened())
        );
        assert!(
            noise.alpha.iter().any(|&a| a < 1.0),
            "the cap must bind somewhere"
        );
    }

    #[test]
    fn parallel_draws_are_the_sequential_stream() {
        use rand::SeedableRng;
        let s = scene(&["domain.particles=[64,64]"]);
        let phi = field(s.len());
        let mut noise = ThermalNoise::new(&s, params(1e-4, 7, 0.0));
        assert!(
            noise.pairs.len() > 2 * super::DRAW_CHUNK,
            "the test needs several tasks"
        );
        let mut xi = vec![0.0; 2 * s.len()];
        noise.draw(&s, &phi, 5, 1.0, &mut xi);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        rng.set_stream(5);
        for (k, &(i, j, a)) in noise.pairs.iter().enumerate() {
            let [z1, z2] = super::standard_normal_pair(&mut rng);
            let c = cholesky(noise.pair_mobility(i as usize, j as usize));
            let s = (2.0 * 1e-4 * a).sqrt();
            let expected = [s * c[0] * z1, s * (c[1] * z1 + c[2] * z2)];
            assert_eq!(noise.fluxes[k], expected, "pair {k}");
        }
    }
}
