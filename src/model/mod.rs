//! Homogeneous free energies f0(c) and the phase diagram they imply. A trait, because the paper
//! names the regular solution (Eq. 5) and Flory–Huggins as alternatives, and the polynomial double
//! well is the usual test case. One file per free energy: its parameters (the scene keys under
//! `[model]`), their checks, and f0 with its derivatives. The ternary Flory–Huggins model
//! (`flory_huggins_ternary`, two fields) is not a `FreeEnergy`: it has its own 2×2 derivatives and
//! its own phase diagram (`ternary_phase_diagram`).

mod double_well;
mod flory_huggins;
mod flory_huggins_ternary;
mod phase_diagram;
mod regular_solution;
pub mod ternary_phase_diagram;

pub use double_well::DoubleWell;
pub use flory_huggins::FloryHuggins;
pub use flory_huggins_ternary::{symmetric_eigenvalues, Composition, FloryHugginsTernary, Split};
pub use phase_diagram::PhaseDiagram;
pub use regular_solution::RegularSolution;
pub use ternary_phase_diagram::{TernaryPhaseDiagram, TieLine};

/// A homogeneous free-energy density f0(c) per unit volume.
pub trait FreeEnergy: Send + Sync {
    fn f(&self, c: f64) -> f64;
    fn df(&self, c: f64) -> f64;
    fn d2f(&self, c: f64) -> f64;
    /// Whether f0 has logarithms, so that c must stay inside (0, 1).
    fn is_logarithmic(&self) -> bool;
    /// An interval that certainly contains both binodal compositions, for the phase-diagram search.
    fn search_range(&self) -> (f64, f64);

    // The convex–concave split f0 = f_vex + f_cave of the convex-splitting scheme: f_vex convex
    // and singular at 0 and 1 (treated implicitly), f_cave concave (explicit). A negative ω or χ
    // makes the c(1−c) term convex; it then belongs to f_vex and f_cave = 0.

    /// Whether f0 has such a split (the logarithmic energies); the scheme refuses the others.
    fn has_convex_split(&self) -> bool {
        false
    }
    /// f_vex(c).
    fn vex_f(&self, c: f64) -> f64 {
        self.f(c)
    }
    /// f_vex'(c).
    fn vex_df(&self, c: f64) -> f64 {
        self.df(c)
    }
    /// f_vex''(c) > 0.
    fn vex_d2f(&self, c: f64) -> f64 {
        self.d2f(c)
    }
    /// f_cave'(c).
    fn cave_df(&self, _c: f64) -> f64 {
        0.0
    }
    /// A bound on |f_cave''| (the Lipschitz constant of f_cave'): 2ω or 2 kBT χ, 0 when convex.
    fn cave_curvature(&self) -> f64 {
        0.0
    }
}

/// x ln x, continued by its limit 0 at x = 0.
fn xlnx(x: f64) -> f64 {
    if x > 0.0 {
        x * x.ln()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convex_split_adds_up() {
        let energies: Vec<Box<dyn FreeEnergy>> = vec![
            Box::new(RegularSolution {
                omega: 1.0,
                kbt: 0.05,
            }),
            Box::new(RegularSolution {
                omega: -0.5,
                kbt: 0.21,
            }),
            Box::new(FloryHuggins {
                kbt: 1.0,
                n1: 100.0,
                n2: 1.0,
                chi: 0.8,
            }),
            Box::new(FloryHuggins {
                kbt: 1.0,
                n1: 1.0,
                n2: 1.0,
                chi: -0.3,
            }),
        ];
        for fe in &energies {
            assert!(fe.has_convex_split());
            for c in [1e-9f64, 0.01, 0.3, 0.5, 0.9, 1.0 - 1e-9] {
                let h = 1e-3; // f_cave is quadratic: central differences are exact
                let cave_d2 = (fe.cave_df(c + h) - fe.cave_df(c - h)) / (2.0 * h);
                let hv = 1e-7 * c.min(1.0 - c);
                let vex_d = (fe.vex_f(c + hv) - fe.vex_f(c - hv)) / (2.0 * hv);
                // (Differences of f at c ≈ 1e-9 are round-off: check f_vex' there only through f0'.)
                assert!(
                    c.min(1.0 - c) < 1e-3
                        || (vex_d - fe.vex_df(c)).abs() < 1e-5 * (1.0 + vex_d.abs()),
                    "vex_f' at {c}"
                );
                assert!(
                    (fe.vex_df(c) + fe.cave_df(c) - fe.df(c)).abs() < 1e-9 * (1.0 + fe.df(c).abs())
                );
                assert!(
                    (fe.vex_d2f(c) + cave_d2 - fe.d2f(c)).abs() < 1e-6 * (1.0 + fe.d2f(c).abs())
                );
                assert!(fe.vex_d2f(c) > 0.0 && cave_d2 <= 1e-9);
                assert!(-cave_d2 <= fe.cave_curvature() + 1e-9);
            }
        }
        assert!(!DoubleWell {
            rho_s: 1.0,
            c_alpha: 0.3,
            c_beta: 0.7
        }
        .has_convex_split());
    }
}
