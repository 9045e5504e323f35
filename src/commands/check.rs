//! `sphch check`: what a scene needs and whether it is well posed, without running it.

use crate::error::Result;
use crate::model::PhaseDiagram;
use crate::operators::memory_estimate;
use crate::scene::Scene;
use crate::stability::{explicit_limit_from, lambda_min, linear_stability, max_curvature};
use std::f64::consts::PI;
use std::fmt::Write;

/// The report of `sphch check`.
pub fn report(scene: &Scene) -> Result<String> {
    let cfg = &scene.config;
    let c = scene.initial_field()?;
    let mean = c.iter().sum::<f64>() / c.len() as f64;
    let range = c
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let nl = &scene.neighbors;
    let counts: Vec<usize> = (0..nl.len()).map(|i| nl.neighbors(i).len()).collect();
    let (nmin, nmax) = (
        counts.iter().min().copied().unwrap_or(0),
        counts.iter().max().copied().unwrap_or(0),
    );
    let nmean = nl.pairs() as f64 / nl.len() as f64;
    let implicit = !cfg.time.is_explicit();
    let mem = memory_estimate(scene.len() as f64, nmean, implicit);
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
    let l = &scene.lattice;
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
    let _ = writeln!(s, "kernel: quintic spline, support {support} (h = {}) spacings, neighbours per particle {nmin}..{nmax} (mean {nmean:.1})", support / 3.0);
    let _ = writeln!(
        s,
        "operator: {} nonzeros in L{}",
        scene.laplacian.matrix.nnz(),
        if implicit {
            format!(", about {} in L²", nnz_squared_estimate(scene))
        } else {
            String::new()
        }
    );
    let _ = writeln!(s, "memory estimate: {:.1} MB", mem / 1e6);
    if let Some(pd) = PhaseDiagram::of(fe) {
        let _ = writeln!(
            s,
            "phase diagram: binodal {:.7} / {:.7}, spinodal {:.5} / {:.5}",
            pd.binodal.0, pd.binodal.1, pd.spinodal.0, pd.spinodal.1
        );
    } else {
        let _ = writeln!(s, "phase diagram: f0 is convex, a single phase");
    }
    let crate::config::ModelConfig::Binary(model) = &cfg.model;
    let auto = crate::integrate::auto::AutoChoice::of(fe, &model.mobility);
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
        "initial field: mean {mean:.6}, range [{:.6}, {:.6}], f0''(mean) = {f2:.5}",
        range.0, range.1
    );
    let law = scene.mobility_law;
    match law {
        crate::config::Mobility::Constant(m) => {
            let _ = writeln!(s, "mobility: constant M = {m}");
        }
        crate::config::Mobility::Degenerate { m0 } => {
            let at: Vec<String> = compositions
                .iter()
                .map(|&c0| format!("M({c0:.4}) = {:.5}", law.at(c0)))
                .collect();
            let _ = writeln!(
                s,
                "mobility: degenerate M(c) = {m0} c(1−c), {}; largest M_ref = {:.5} (the explicit limit and the implicit part use it)",
                at.join(", "),
                scene.mobility
            );
        }
    }
    let _ = writeln!(s, "explicit stability: λ_min = {lmin:.6}, largest f0'' = {f2max:.4}: dt < {limit:.5} (biharmonic alone: {bih:.5})");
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
        );
        match ls.band {
            Some((lo, hi)) => {
                let _ = writeln!(
                    s,
                    "linear stability at c0 = {c0:.4}: growing band k = {lo:.4}..{hi:.4} (wavelength {:.2}..{:.2}), fastest wavelength {:.2} growing at {:.5}",
                    2.0 * PI / hi,
                    2.0 * PI / lo,
                    2.0 * PI / ls.k_fastest,
                    ls.sigma_fastest
                );
            }
            None => {
                let _ = writeln!(s, "linear stability at c0 = {c0:.4}: no growing mode (metastable or stable mixture)");
            }
        }
        if ls.sigma_grid.iter().any(|&g| g > 0.0) {
            grid_growth.get_or_insert(ls.sigma_grid);
        }
    }
    if let Some(sigma_grid) = grid_growth {
        let _ = writeln!(
            s,
            "warning: grid-scale modes grow (σ(π,0) = {:.4}, σ(π,π) = {:.4}): κ|λ| saturates below |f0''(c0)|, so the pattern will pixelate and coarsening can pin. Use a narrower kernel (support_radius ≈ 3 spacings).",
            sigma_grid[0], sigma_grid[1]
        );
    }
    Ok(s)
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

fn nnz_squared_estimate(scene: &Scene) -> usize {
    let r = 2.0 * scene.kernel.support_radius() / scene.lattice.spacing;
    (scene.len() as f64 * (PI * r * r)) as usize
}
