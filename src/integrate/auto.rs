//! `time.scheme = "auto"`: the scheme a scene runs, chosen from its phase diagram before the
//! first step. Deterministic in the free energy alone, so a resumed run picks what the run did.
//!
//! **The quantity.** The linearly-stabilised scheme needs `S ≥ ½ max f0''` over the compositions
//! c takes, and the phases take the binodal ones: S follows `f0''(binodal)`. What drives the
//! separation is the negative curvature in the spinodal region, at most `D = max(−f0'')`. A step
//! that resolves the growth of the fastest mode (Δt ≈ 1/σ, σ = M f0''²/(4κ) at wave number
//! λ = |f0''|/(2κ)) is slowed by the stabilisation by the factor `1 + Δt M λ S = 1 + 2S/|f0''|`,
//! so the ratio
//!
//! `q = max f0''(binodal) / max(−f0'')`
//!
//! says how much smaller than the dynamics' own time scale the stabilised steps must be. It is a
//! property of f0 alone (it does not depend on c0, so a metastable or layered start is judged
//! like any other).
//!
//! **The thresholds.** SBDF2 wins by 30–40× where it completes (measured up to q = 81.5) and
//! fails from q = 326 on; the threshold sits between, at their geometric mean, `q > 160`. It
//! errs on the side of the scheme that cannot fail: Flory–Huggins with N = 100 lies above it,
//! where SBDF2 happens to complete, but q cannot tell it from a regular solution that SBDF2
//! fails. A degenerate mobility (convex splitting by Newton–GMRES, `newton::mobility`) has its
//! own threshold, `q > 70`: SBDF2 treats L_M μ − M_ref L(S − κL)c explicitly, and where M ≪ M_ref
//! at the phases' edges that lets c overshoot past 0 from a shallower quench on than with a
//! constant M. The measurements behind both are in `results/stiff/README.md` ("The auto
//! scheme's thresholds").
//!
//! The double well (no convex–concave split) and a convex f0 (no phase diagram) always get the
//! semi-implicit scheme.

use crate::config::{Mobility, SceneConfig, Scheme};
use crate::model::{FreeEnergy, PhaseDiagram};
use crate::numbers::sig;

/// Above this `q` auto picks convex splitting (for a free energy that has the split).
pub const DEEP_QUENCH: f64 = 160.0;
/// The same with a degenerate mobility, where SBDF2 fails from a shallower quench on.
pub const DEEP_QUENCH_DEGENERATE: f64 = 70.0;

/// The schemes auto picks between.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Picked {
    /// Linearly-stabilised semi-implicit (SBDF2 at order 2).
    SemiImplicit,
    ConvexSplitting,
}

/// What auto picked and why.
#[derive(Clone, Debug, PartialEq)]
pub struct AutoChoice {
    pub picked: Picked,
    /// `q`, where the free energy separates.
    pub stiffness: Option<f64>,
    /// One sentence: the numbers the choice rests on.
    pub reason: String,
}

/// `q = max f0''(binodal) / max(−f0'')` and its two parts; `None` for a convex f0.
pub fn stiffness(fe: &dyn FreeEnergy) -> Option<(f64, f64, f64)> {
    let pd = PhaseDiagram::of(fe)?;
    let f2b = fe.d2f(pd.binodal.0).max(fe.d2f(pd.binodal.1));
    let (a, b) = pd.spinodal;
    let n = 400;
    let drive = (0..=n)
        .map(|i| -fe.d2f(a + (b - a) * i as f64 / n as f64))
        .fold(0.0f64, f64::max);
    (drive > 0.0 && f2b.is_finite()).then(|| (f2b / drive, f2b, drive))
}

impl AutoChoice {
    /// The choice for a free energy and a mobility (the threshold on q depends on whether M is
    /// constant).
    pub fn of(fe: &dyn FreeEnergy, mobility: &Mobility) -> AutoChoice {
        let semi = |stiffness, reason| AutoChoice {
            picked: Picked::SemiImplicit,
            stiffness,
            reason,
        };
        let Some((q, f2b, drive)) = stiffness(fe) else {
            return semi(
                None,
                "f0 is convex (a single phase): no quench to be deep".into(),
            );
        };
        let numbers = format!(
            "f0'' at the binodal ({}) is q = {} times the largest −f0'' of the spinodal region ({})",
            sig(f2b),
            sig(q),
            sig(drive)
        );
        if !fe.has_convex_split() {
            return semi(
                Some(q),
                format!("{numbers}, but this free energy has no convex–concave split"),
            );
        }
        let (threshold, which) = if mobility.is_constant() {
            (DEEP_QUENCH, "")
        } else {
            (
                DEEP_QUENCH_DEGENERATE,
                " (the threshold for a degenerate mobility)",
            )
        };
        if q > threshold {
            AutoChoice {
                picked: Picked::ConvexSplitting,
                stiffness: Some(q),
                reason: format!(
                    "{numbers}, above {threshold}{which}: a deep quench, where the stabilised scheme fails or crawls"
                ),
            }
        } else {
            semi(
                Some(q),
                format!("{numbers}, not above {threshold}{which}: the stabilised scheme is faster"),
            )
        }
    }

    /// The scheme's key value.
    pub fn name(&self) -> &'static str {
        match self.picked {
            Picked::SemiImplicit => "semi_implicit",
            Picked::ConvexSplitting => "convex_splitting",
        }
    }

    /// The note a run prints and records.
    pub fn note(&self, order: u8) -> String {
        let what = match (self.picked, order) {
            (Picked::SemiImplicit, 2) => "\"semi_implicit\" (SBDF2)".to_string(),
            (Picked::SemiImplicit, _) => "\"semi_implicit\" (order 1)".to_string(),
            (Picked::ConvexSplitting, o) => format!("\"convex_splitting\" (order {o})"),
        };
        format!("time.scheme = \"auto\" picked {what}: {}", self.reason)
    }
}

/// For a scene with `time.scheme = "auto"`: the choice, and the note it prints.
pub fn for_scene(cfg: &SceneConfig) -> Option<(AutoChoice, String)> {
    let Scheme::Auto(params) = &cfg.time.scheme else {
        return None;
    };
    let crate::config::ModelConfig::Binary(model) = &cfg.model else {
        return None;
    };
    let choice = AutoChoice::of(model.free_energy.get(), &model.mobility);
    let note = choice.note(params.step.order);
    Some((choice, note))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DoubleWell, FloryHuggins, RegularSolution};

    fn pick(fe: &dyn FreeEnergy) -> Picked {
        AutoChoice::of(fe, &Mobility::Constant(1.0)).picked
    }

    /// The cases the threshold was chosen from, each on its side of it.
    #[test]
    fn picks_by_the_depth_of_the_quench() {
        let rs = |kbt| RegularSolution { omega: 1.0, kbt };
        assert_eq!(pick(&rs(0.21)), Picked::SemiImplicit);
        assert_eq!(pick(&rs(0.15)), Picked::SemiImplicit);
        for kbt in [0.12, 0.1, 0.05] {
            assert_eq!(pick(&rs(kbt)), Picked::ConvexSplitting, "kBT = {kbt}");
        }
        let fh = FloryHuggins {
            kbt: 1.0,
            n1: 100.0,
            n2: 1.0,
            chi: 0.8,
        };
        assert_eq!(pick(&fh), Picked::ConvexSplitting);
        let dw = DoubleWell {
            rho_s: 5.0,
            c_alpha: 0.3,
            c_beta: 0.7,
        };
        assert_eq!(pick(&dw), Picked::SemiImplicit);
        // Above the critical point (kBT > ω/2) f0 is convex: one phase, no deep quench.
        let one_phase = AutoChoice::of(&rs(0.6), &Mobility::Constant(1.0));
        assert_eq!(
            (one_phase.picked, one_phase.stiffness),
            (Picked::SemiImplicit, None)
        );
    }

    /// A degenerate mobility moves the threshold down to 70: kBT = 0.15 (q = 82), where SBDF2
    /// failed with M = 4 c(1−c), gets convex splitting; kBT = 0.16 (q = 58) keeps SBDF2.
    #[test]
    fn a_degenerate_mobility_picks_convex_splitting_from_a_shallower_quench() {
        let rs = |kbt| RegularSolution { omega: 1.0, kbt };
        let degenerate = Mobility::Degenerate { m0: 4.0 };
        let pick_m = |kbt, m: &Mobility| AutoChoice::of(&rs(kbt), m).picked;
        assert_eq!(pick_m(0.15, &degenerate), Picked::ConvexSplitting);
        assert_eq!(pick_m(0.15, &Mobility::Constant(1.0)), Picked::SemiImplicit);
        for kbt in [0.21, 0.16] {
            assert_eq!(
                pick_m(kbt, &degenerate),
                Picked::SemiImplicit,
                "kBT = {kbt}"
            );
        }
        for kbt in [0.12, 0.05] {
            assert_eq!(
                pick_m(kbt, &degenerate),
                Picked::ConvexSplitting,
                "kBT = {kbt}"
            );
        }
        let why = AutoChoice::of(&rs(0.15), &degenerate).reason;
        assert!(
            why.contains("above 70 (the threshold for a degenerate mobility)"),
            "{why}"
        );
    }

    /// q against a hand computation: the regular solution's binodal solves
    /// (1 − 2c) + kBT ln(c/(1−c)) = 0 (symmetric), its f0'' is kBT/(c(1−c)) − 2ω, and the
    /// largest −f0'' is at c = ½: 2ω − 4kBT.
    #[test]
    fn stiffness_is_the_hand_computed_ratio() {
        let kbt = 0.21;
        let (mut a, mut b) = (1e-6f64, 0.1f64);
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            let g = 1.0 - 2.0 * m + kbt * (m / (1.0 - m)).ln();
            if g > 0.0 {
                b = m
            } else {
                a = m
            }
        }
        let c = 0.5 * (a + b);
        let want = (kbt / (c * (1.0 - c)) - 2.0) / (2.0 - 4.0 * kbt);
        let (q, _, drive) = stiffness(&RegularSolution { omega: 1.0, kbt }).unwrap();
        assert!((drive - (2.0 - 4.0 * kbt)).abs() < 1e-9, "{drive}");
        assert!((q - want).abs() < 1e-6 * want, "{q} vs {want}");
    }
}
