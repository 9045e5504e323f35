//! `sphch check`: what a scene needs and whether it is well posed, without running it.

use crate::config::{SceneConfig, TernaryMobility};
use crate::error::Result;
use crate::model::ternary_phase_diagram::{self, FamilyEnd, OnePhase, TernaryPhaseDiagram};
use crate::model::{Composition, PhaseDiagram};
use crate::numbers::sig;
use crate::scene::Scene;
use crate::stability::{explicit_limit_from, lambda_min, linear_stability, max_curvature};
use std::f64::consts::PI;
use std::fmt::Write;

/// `sphch check` on any scene: a binary one is built and reported by [`report`], a ternary one
/// (which cannot be built yet) by [`ternary_report`].
pub fn check(cfg: SceneConfig) -> Result<String> {
    if cfg.model.is_ternary() {
        ternary_report(&cfg)
    } else {
        report(&Scene::build(cfg)?)
    }
}

/// The report of `sphch check`.
pub fn report(scene: &Scene) -> Result<String> {
    let cfg = &scene.config;
    let l = &scene.lattice;
    let c = scene.initial_field()?;
    let mean = c.iter().sum::<f64>() / c.len() as f64;
    let range = c
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let (nmin, nmax) = scene.laplacian.neighbour_range();
    let nmean = (scene.laplacian.nnz() - scene.len()) as f64 / scene.len() as f64;
    let implicit = !cfg.time.is_explicit();
    let mem = crate::memory::estimate(cfg, nmean);
    let lmin = lambda_min(scene);
    let fe = &*scene.free_energy;
    let f2max = max_curvature(fe, range);
    let limit = explicit_limit_from(lmin, scene.kappa, scene.mobility, f2max);
    let bih = explicit_limit_from(lmin, scene.kappa, scene.mobility, 0.0);
    let f2 = fe.d2f(mean);
    // A layered start is analysed band by band; its mean composition exists nowhere in it.
    let compositions: Vec<f64> = match &cfg.initial {
        crate::config::InitialConfig::Layers(l) => l.layers.iter().map(|b| b.c0).collect(),
        _ => vec![mean],
    };
    let mut s = String::new();
    let support = scene.kernel.support_radius() / l.spacing;
    let _ = writeln!(
        s,
        "scene {}: {} particles ({:?}), spacing {}, boundaries {:?}",
        cfg.name,
        scene.len(),
        l.counts,
        l.spacing,
        cfg.domain.boundary
    );
    if !cfg.lattice_scene() {
        let _ = writeln!(s, "{}", particle_line(cfg));
    }
    if cfg.kernel.laplacian == crate::config::LaplacianKind::Corrected {
        let _ = writeln!(s, "corrected operator: {} of {} particles keep Brookshaw's row (a renormalised weight < 0: near a free surface, or where the disorder is strongest)", scene.brookshaw_rows, scene.len());
    }
    let shape = if l.dim() == 3 { "sphere" } else { "disc" };
    let _ = writeln!(s, "kernel: quintic spline, support {} (h = {}) spacings, neighbours per particle {nmin}..{nmax} (mean {}; the support's {shape} holds about {})", sig(support), sig(support / 3.0), sig(nmean), sig(cfg.kernel.neighbours_estimate(l.dim())));
    let _ = writeln!(
        s,
        "operator: {} nonzeros in L{}",
        scene.laplacian.nnz(),
        if implicit {
            format!(", about {} in L²", nnz_squared_estimate(scene))
        } else {
            String::new()
        }
    );
    let _ = writeln!(s, "memory estimate: {} MB", sig(mem / 1e6));
    if let Some(pd) = PhaseDiagram::of(fe) {
        let _ = writeln!(
            s,
            "phase diagram: binodal {} / {}, spinodal {} / {}",
            sig(pd.binodal.0),
            sig(pd.binodal.1),
            sig(pd.spinodal.0),
            sig(pd.spinodal.1)
        );
    } else {
        let _ = writeln!(s, "phase diagram: f0 is convex, a single phase");
    }
    let auto = crate::integrate::auto::AutoChoice::of(fe, &scene.mobility_law);
    let _ = writeln!(
        s,
        "scheme: {}; time.scheme = \"auto\" {} \"{}\": {}",
        scheme_name(&cfg.time.scheme),
        if matches!(cfg.time.scheme, crate::config::Scheme::Auto(_)) {
            "picks"
        } else {
            "would pick"
        },
        auto.name(),
        auto.reason
    );
    let _ = writeln!(
        s,
        "initial field: mean {}, range [{}, {}], f0''(mean) = {}",
        sig(mean),
        sig(range.0),
        sig(range.1),
        sig(f2)
    );
    let law = scene.mobility_law;
    match law {
        crate::config::Mobility::Constant(m) => {
            let _ = writeln!(s, "mobility: constant M = {m}");
        }
        crate::config::Mobility::Degenerate { m0 } => {
            let at: Vec<String> = compositions
                .iter()
                .map(|&c0| format!("M({}) = {}", sig(c0), sig(law.at(c0))))
                .collect();
            let _ = writeln!(
                s,
                "mobility: degenerate M(c) = {m0} c(1−c), {}; largest M_ref = {} (the explicit limit, the semi-implicit scheme's implicit part and convex splitting's Douglas–Dupont term use it)",
                at.join(", "),
                sig(scene.mobility)
            );
        }
    }
    let _ = writeln!(
        s,
        "explicit stability: λ_min = {}, largest f0'' = {}: dt < {} (biharmonic alone: {})",
        sig(lmin),
        sig(f2max),
        sig(limit),
        sig(bih)
    );
    if let crate::config::Scheme::Explicit(crate::config::ExplicitConfig { dt }) = cfg.time.scheme {
        let verdict = if dt < limit { "stable" } else { "UNSTABLE" };
        let _ = writeln!(
            s,
            "  time.dt = {dt}: {verdict}; {:.3e} steps to t_end",
            cfg.time.t_end / dt
        );
    }
    let mut grid_growth = None;
    for &c0 in &compositions {
        let ls = linear_stability(
            &scene.stencil,
            fe.d2f(c0),
            scene.kappa,
            law.at(c0),
            scene.lattice.spacing,
            l.dim(),
        );
        match ls.band {
            Some((lo, hi)) => {
                let _ = writeln!(
                    s,
                    "linear stability at c0 = {}: growing band k = {}..{} (wavelength {}..{}), fastest wavelength {} growing at {}",
                    sig(c0),
                    sig(lo),
                    sig(hi),
                    sig(2.0 * PI / hi),
                    sig(2.0 * PI / lo),
                    sig(2.0 * PI / ls.k_fastest),
                    sig(ls.sigma_fastest)
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "linear stability at c0 = {}: no growing mode (metastable or stable mixture)",
                    sig(c0)
                );
            }
        }
        let _ = writeln!(s, "  grid scale: {}", grid_rates(&ls.sigma_grid, l.dim()));
        if ls.sigma_grid.iter().any(|&g| g > 0.0) {
            grid_growth.get_or_insert(ls.sigma_grid);
        }
    }
    for w in cfg.warnings() {
        let _ = writeln!(s, "warning: {w}");
    }
    if let Some(sigma_grid) = grid_growth {
        let rates = grid_rates(&sigma_grid, l.dim());
        let _ = writeln!(
            s,
            "warning: grid-scale modes grow ({rates}): κ|λ| saturates below |f0''(c0)|, so the pattern will pixelate and coarsening can pin. Use a narrower kernel (support_radius ≈ 3 spacings).",
        );
    }
    Ok(s)
}

/// The growth rates of the grid-scale modes (π, 0[, 0]), (π, π[, 0]) and, in 3D, (π, π, π).
fn grid_rates(sigma: &[f64; 3], dim: usize) -> String {
    if dim == 3 {
        format!(
            "σ(π,0,0) = {}, σ(π,π,0) = {}, σ(π,π,π) = {}",
            sig(sigma[0]),
            sig(sigma[1]),
            sig(sigma[2])
        )
    } else {
        format!("σ(π,0) = {}, σ(π,π) = {}", sig(sigma[0]), sig(sigma[1]))
    }
}

fn scheme_name(s: &crate::config::Scheme) -> &'static str {
    use crate::config::Scheme;
    match s {
        Scheme::Explicit(_) => "explicit",
        Scheme::SemiImplicit(_) => "semi_implicit",
        Scheme::ConvexSplitting(_) => "convex_splitting",
        Scheme::Auto(_) => "auto",
    }
}

/// The pattern of L² reaches twice the support: a disc in 2D, a sphere in 3D.
fn nnz_squared_estimate(scene: &Scene) -> usize {
    let r = 2.0 * scene.kernel.support_radius() / scene.lattice.spacing;
    let per_row = if scene.lattice.dim() == 3 {
        4.0 / 3.0 * PI * r * r * r
    } else {
        PI * r * r
    };
    (scene.len() as f64 * per_row) as usize
}

fn composition(c: &Composition) -> String {
    format!(
        "(φ_P, φ_N) = ({}, {}), φ_S = {}",
        sig(c.p),
        sig(c.n),
        sig(c.s)
    )
}

fn matrix(m: [[f64; 2]; 2]) -> String {
    format!(
        "[[{}, {}], [{}, {}]]",
        sig(m[0][0]),
        sig(m[0][1]),
        sig(m[1][0]),
        sig(m[1][1])
    )
}

/// What a scene off the paper's lattice uses: its particles, its operator and its solvers.
fn particle_line(cfg: &SceneConfig) -> String {
    let operator = match cfg.kernel.laplacian {
        crate::config::LaplacianKind::Brookshaw => "Brookshaw's Laplacian",
        crate::config::LaplacianKind::Corrected => {
            "the corrected (renormalised, conservative) Laplacian"
        }
    };
    format!(
        "particles: {}; {operator}; the implicit schemes solve with sparse Cholesky or CG (the FFT and Fourier-banded solvers need the box's lattice and Brookshaw's operator)",
        cfg.domain.describe()
    )
}

/// The report of `sphch check` on a ternary scene: the model, the phase diagram, and at each
/// initial composition the spinodal test (eigenvalues of the Hessian) and the tie-line.
pub fn ternary_report(cfg: &SceneConfig) -> Result<String> {
    let model = super::phase_diagram::ternary_model(cfg, "the ternary report")?;
    let fe = &model.free_energy;
    let compositions = super::phase_diagram::initial_compositions(cfg)?;
    let d = &cfg.domain;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "scene {}: {} particles ({:?}), spacing {}, boundaries {:?}",
        cfg.name,
        d.particle_count(),
        d.particles,
        d.spacing,
        d.boundary
    );
    if !cfg.lattice_scene() {
        let _ = writeln!(s, "{}", particle_line(cfg));
    }
    let support = cfg.kernel.support_in_spacings();
    let _ = writeln!(
        s,
        "kernel: quintic spline, support {support} (h = {}) spacings",
        sig(support / 3.0)
    );
    let _ = writeln!(
        s,
        "model: ternary Flory–Huggins, polymer P, solvent S, non-solvent N; N_P = {}, N_S = {}, N_N = {}; χ_PS = {}, χ_PN = {}, χ_SN = {}; κ_P = {}, κ_N = {} (energies in kBT per site)",
        fe.n_p, fe.n_s, fe.n_n, fe.chi_ps, fe.chi_pn, fe.chi_sn, model.kappa_p, model.kappa_n
    );
    let _ = writeln!(
        s,
        "  fields (φ_P, φ_N), φ_S = 1 − φ_P − φ_N; chemical potentials are exchange potentials against the solvent, μ_a = ∂f/∂φ_a − ∂f/∂φ_S"
    );
    let a = fe.stabilization();
    let q = fe.chi_hessian();
    if a == 0.0 {
        let _ = writeln!(
            s,
            "  χ part: Hessian {} is negative semi-definite (4 χ_PS χ_SN ≥ b², b = χ_PN − χ_PS − χ_SN = {}): concave, the convex splitting needs no A",
            matrix(q),
            sig(fe.b())
        );
    } else {
        let _ = writeln!(
            s,
            "  χ part: Hessian {} is not negative semi-definite (b = χ_PN − χ_PS − χ_SN = {}, b² = {} vs 4 χ_PS χ_SN = {}): the convex splitting treats A(φ_P² + φ_N²) implicitly, A = {}",
            matrix(q),
            sig(fe.b()),
            sig(fe.b().powi(2)),
            sig(4.0 * fe.chi_ps * fe.chi_sn),
            sig(a)
        );
    }
    match model.mobility {
        TernaryMobility::Scalar(m) => {
            let _ = writeln!(s, "mobility: constant M = {m} I");
        }
        TernaryMobility::Matrix(m) => {
            let ev = crate::model::symmetric_eigenvalues(m);
            let _ = writeln!(
                s,
                "mobility: constant M = {} (eigenvalues {}, {})",
                matrix(m),
                sig(ev[0]),
                sig(ev[1])
            );
        }
        TernaryMobility::Composition { m_p, m_n } => {
            let at: Vec<String> = compositions
                .iter()
                .map(|(label, phi)| {
                    format!(
                        "{label}: {}",
                        matrix(model.mobility.at(&Composition::from_pn(*phi)))
                    )
                })
                .collect();
            let _ = writeln!(
                s,
                "mobility: composition-dependent, m_P = {m_p}, m_S = m_N = {m_n}: M_ab = m_a φ_a δ_ab − m_a φ_a m_b φ_b / Σ_k m_k φ_k; {}",
                at.join("; ")
            );
        }
    }
    let pd = TernaryPhaseDiagram::of(fe);
    if pd.families.is_empty() {
        let _ = writeln!(
            s,
            "phase diagram: no unstable composition on a 200-division grid: f is convex, one phase everywhere"
        );
    }
    for (k, f) in pd.families.iter().enumerate() {
        // The tie-line at end 0 is the family's first, at end 1 its last.
        let end = |e: usize| match f.ends[e] {
            FamilyEnd::Critical(c) => format!(
                "a critical point near (φ_P, φ_N) = ({}, {})",
                sig(c[0]),
                sig(c[1])
            ),
            FamilyEnd::Edge(i) => {
                let edge = ["S–N", "P–N", "P–S"][i];
                let tl = if e == 0 {
                    f.tie_lines.first()
                } else {
                    f.tie_lines.last()
                };
                match tl {
                    Some(t) => format!(
                        "the {edge} edge (binary coexistence {} / {})",
                        composition(&t.alpha),
                        composition(&t.beta)
                    ),
                    None => format!("the {edge} edge"),
                }
            }
            FamilyEnd::ThreePhase => {
                let tl = if e == 0 {
                    f.tie_lines.first()
                } else {
                    f.tie_lines.last()
                };
                match tl {
                    Some(t) => format!(
                        "a three-phase region (a third phase coexists beyond the tie-line {} / {})",
                        composition(&t.alpha),
                        composition(&t.beta)
                    ),
                    None => "a three-phase region".to_string(),
                }
            }
            FamilyEnd::Stopped => "a point where the continuation stopped".to_string(),
        };
        let _ = writeln!(
            s,
            "phase diagram: two-phase region {}: {} tie-lines from {} to {}",
            k + 1,
            f.tie_lines.len(),
            end(0),
            end(1)
        );
    }
    for (label, phi) in &compositions {
        let c = Composition::from_pn(*phi);
        let st = ternary_phase_diagram::stability(fe, *phi);
        let verdict = if st.unstable() {
            "UNSTABLE: inside the spinodal, it decomposes spontaneously"
        } else {
            "locally stable: outside the spinodal"
        };
        let _ = writeln!(
            s,
            "{label} composition {}: Hessian eigenvalues {}, {} (det H = {}): {verdict}",
            composition(&c),
            sig(st.eigenvalues[0]),
            sig(st.eigenvalues[1]),
            sig(st.det)
        );
        match ternary_phase_diagram::tie_line_through(fe, *phi) {
            Ok(tl) => {
                let w = tl.lever(*phi);
                let _ = writeln!(
                    s,
                    "  tie-line through it: α {} and β {}; lever rule: {} of the volume in α, {} in β{}",
                    composition(&tl.alpha),
                    composition(&tl.beta),
                    sig(w[0]),
                    sig(w[1]),
                    if st.unstable() {
                        ""
                    } else {
                        " (metastable: inside the binodal, it separates only by nucleation)"
                    }
                );
            }
            Err(OnePhase::Stable) => {
                let _ = writeln!(
                    s,
                    "  single phase: on the lower convex envelope of f, no tie-line passes through it"
                );
            }
            Err(OnePhase::Unresolved) => {
                let _ = writeln!(
                    s,
                    "  under the convex envelope, but no two-phase tangent plane below f was found (a three-phase region?)"
                );
            }
            Err(OnePhase::Outside) => {
                let _ = writeln!(s, "  outside the simplex");
            }
        }
    }
    let a = fe.stabilization();
    let _ = writeln!(
        s,
        "time stepping: convex splitting of the two fields (the entropy{} implicit, the χ part{} explicit), order {}, {}; `sphch phase-diagram` draws the diagram",
        if a > 0.0 { format!(" + A|φ|², A = {},", sig(a)) } else { String::new() },
        if a > 0.0 { " − A|φ|²" } else { "" },
        cfg.time.scheme.convex_splitting_control().map_or(2, |t| t.order),
        match cfg.time.scheme.convex_splitting_control() {
            Some(t) if t.adaptive => format!("adaptive (tol = {})", t.tol),
            Some(t) => format!("fixed dt = {}", t.dt.unwrap_or(f64::NAN)),
            None => "refused: a ternary scene needs time.scheme = \"convex_splitting\" or \"auto\"".to_string(),
        }
    );
    let noise = model.noise;
    if noise.strength > 0.0 {
        let _ = writeln!(
            s,
            "thermal noise: ε = {:e} (seed {}), a random flux per neighbour pair, stationary state ∝ exp(−F/ε){}",
            noise.strength,
            noise.seed,
            if noise.cap > 0.0 {
                format!(
                    "; model.noise_cap = {}: thinner noise where a fraction lies within that many of its noise's standard deviations of 0",
                    noise.cap
                )
            } else {
                String::new()
            }
        );
    }
    let _ = writeln!(
        s,
        "memory estimate: {} MB",
        sig(crate::memory::estimate(cfg, cfg.kernel.neighbours_estimate(d.dim())) / 1e6)
    );
    Ok(s)
}
