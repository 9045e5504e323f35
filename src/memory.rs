//! The memory a scene needs, estimated from its configuration before anything is allocated. Each
//! part comes from the module that holds it: the operator ([`operators::memory_estimate`]), the
//! linear solver ([`linsolve::factorises`], [`linsolve::fourier_banded`]) and the ternary
//! scheme's work vectors ([`integrate::ternary::work_bytes`]). It lives here rather than in
//! `config`, so that the configuration imports none of the modules that read it.

use crate::bad_input;
use crate::config::{ModelConfig, SceneConfig, SolverKind, TernaryMobility};
use crate::error::Result;
use crate::{integrate, linsolve, operators};

/// The most bytes a scene may need in this build.
const LIMIT_BYTES: f64 = 16e9;

/// Whether the scheme's linear solver factorises a sparse matrix.
pub(crate) fn factorises(cfg: &SceneConfig) -> bool {
    !cfg.time.is_explicit() && linsolve::factorises(&cfg.domain, &cfg.solver.kind)
}

/// Whether the scene holds its operator as a sparse matrix: always where it is assembled from
/// neighbour lists, and on a layered 3D lattice where a sparse solver, a variable mobility or
/// the ternary model's Newton solver asks for it.
fn stores_matrix(cfg: &SceneConfig) -> bool {
    let sparse_solver = !cfg.time.is_explicit()
        && (factorises(cfg) || matches!(cfg.solver.kind, SolverKind::Cg(_)));
    let variable = match &cfg.model {
        ModelConfig::Binary(m) => !m.mobility.is_constant(),
        ModelConfig::Ternary(_) => true,
    };
    !cfg.domain.lattice().has_layer_stencils() || sparse_solver || variable
}

/// Bytes the scene needs, with `neighbours` per particle ([`operators::memory_estimate`]).
pub fn estimate(cfg: &SceneConfig, neighbours: f64) -> f64 {
    let d = &cfg.domain;
    let banded = !cfg.time.is_explicit() && linsolve::fourier_banded(d, &cfg.solver.kind);
    let reach = cfg.kernel.support_in_spacings().ceil() as usize - 1;
    let solver = if banded {
        d.particle_count() * linsolve::fourier_banded::bytes_per_particle(reach)
    } else {
        0.0
    };
    let ternary = match (&cfg.model, cfg.time.scheme.convex_splitting_control()) {
        (ModelConfig::Ternary(m), Some(t)) => integrate::ternary::work_bytes(
            d.particle_count(),
            neighbours,
            t.adaptive,
            matches!(m.mobility, TernaryMobility::Composition { .. }),
            d.lattice().has_layer_stencils(),
            m.noise.strength > 0.0,
            solver,
        ),
        _ => 0.0,
    };
    solver
        + ternary
        + operators::memory_estimate(
            d.particle_count(),
            neighbours,
            d.dim(),
            d.lattice().has_layer_stencils(),
            stores_matrix(cfg),
            factorises(cfg),
        )
}

/// Refuse a scene that cannot fit, before anything is allocated: the command line calls this
/// right after reading the scene, and every scene is checked again when it is built.
pub fn check(cfg: &SceneConfig) -> Result<()> {
    let d = &cfg.domain;
    let bytes = estimate(cfg, cfg.kernel.neighbours_estimate(d.dim()));
    if bytes > LIMIT_BYTES {
        return Err(bad_input!(
            "key `domain.particles` = {:?}: needs about {:.1} GB, more than the 16 GB this build allows",
            d.particles,
            bytes / 1e9
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_too_large_is_refused_and_the_validation_scene_is_not() {
        let ok = crate::config::parse(crate::config::VALIDATION_SCENE, "validation", &[]).unwrap();
        assert!(check(&ok).is_ok());
        assert!(estimate(&ok, 28.0) > 0.0);
        let big = crate::config::parse(
            crate::config::VALIDATION_SCENE,
            "validation",
            &["domain.particles=[100000,100000]".into()],
        )
        .unwrap();
        let e = check(&big).unwrap_err().to_string();
        assert!(e.contains("GB") && e.contains("domain.particles"), "{e}");
    }
}
