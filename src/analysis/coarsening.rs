//! The coarsening regime of a run: which snapshots to fit Ω ∝ t^a over, and the fit.
//!
//! **Range rule** (written into `coarsening.json` as `range_rule`):
//!
//! Ω is the Canny edge length in 2D (as the paper measures it) and the area of the c = 0.5
//! isosurface in 3D, where the paper has no counterpart and Canny's image steps were not
//! carried over ([`Omega`]).
//!
//! * *Start, t_min*: the first snapshot after which Ω decreases at every later
//!   snapshot up to t_max (the end of the early stage). Before it Ω rises, as the spinodal
//!   modulation grows through the detector's absolute thresholds, peaks when interfaces exist
//!   everywhere, and may still wobble while they sharpen; none of that is coarsening. Only the
//!   ordering of Ω is used, never its slope, so the rule does not lean towards any exponent.
//! * *End, t_max*: the last snapshot whose structure length 2π/⟨k⟩ is at most a fraction
//!   `box_fraction` (default ¼) of the shorter box side. Beyond that a box holds only a few
//!   domains, each disappearance is a visible step in Ω, and the pattern feels the periodic box
//!   (finite-size saturation).
//! * t = 0 is never used. A range shorter than one decade is fitted anyway, and reported with
//!   `decades < 1` and a warning.

use super::fit::{fit_power_law, PowerLawFit};

/// One snapshot's measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measures {
    pub t: f64,
    /// Canny edge length (2D; NaN in 3D).
    pub omega_canny: f64,
    /// Iso-line length (2D) or isosurface area (3D) at c = 0.5.
    pub omega_contour: f64,
    /// 2π/⟨k⟩ from the structure factor's first moment.
    pub length_sk: f64,
}

/// Which measure is Ω: the one the range rule orders and the main fit follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Omega {
    /// Canny edge length, the paper's measure (2D).
    Canny,
    /// The c = 0.5 iso-line's length (2D) or isosurface's area (3D).
    Contour,
}

impl Omega {
    /// This measure in `m`.
    pub fn of(self, m: &Measures) -> f64 {
        match self {
            Omega::Canny => m.omega_canny,
            Omega::Contour => m.omega_contour,
        }
    }

    /// Its name in messages and labels.
    pub fn name(self) -> &'static str {
        match self {
            Omega::Canny => "Ω_canny",
            Omega::Contour => "Ω_contour",
        }
    }
}

/// The chosen range and the fits over it.
#[derive(Clone, Debug)]
pub struct CoarseningFit {
    /// Indices (into the measures, sorted by t) of the first and last snapshot fitted.
    pub first: usize,
    pub last: usize,
    pub t_min: f64,
    pub t_max: f64,
    /// log10(t_max / t_min).
    pub decades: f64,
    /// Which measure is Ω.
    pub omega_measure: Omega,
    /// Ω ∝ t^a.
    pub omega: PowerLawFit,
    /// Ω_contour ∝ t^a over the same snapshots (in 3D the same as `omega`).
    pub contour: Option<PowerLawFit>,
    /// 2π/⟨k⟩ ∝ t^b over the same snapshots (b = −a for a self-similar pattern).
    pub length_sk: Option<PowerLawFit>,
}

/// Why no fit could be made.
#[derive(Clone, Debug, PartialEq)]
pub enum RangeError {
    /// No snapshot with t > 0 and a finite structure length below the cut-off.
    Empty { length_limit: f64 },
    /// Fewer than three snapshots in the range.
    TooFew {
        n: usize,
        t_min: f64,
        t_max: f64,
        length_limit: f64,
        omega: Omega,
    },
}

impl std::fmt::Display for RangeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RangeError::Empty { length_limit } => write!(
                f,
                "no snapshot with t > 0, an interface, and structure length 2π/<k> ≤ {length_limit}"
            ),
            RangeError::TooFew {
                n,
                t_min,
                t_max,
                length_limit,
                omega,
            } => write!(
                f,
                "only {n} snapshot(s) in the coarsening range t = {t_min} .. {t_max} \
                 ({} decreasing, 2π/<k> ≤ {length_limit}); a fit needs at least 3",
                omega.name()
            ),
        }
    }
}

/// Apply the range rule (module docs) to `m` (sorted by t) with `omega` as Ω, and fit.
/// `length_limit` is the largest structure length admitted (box_fraction × shorter box side).
pub(crate) fn fit_coarsening(
    m: &[Measures],
    length_limit: f64,
    omega: Omega,
) -> Result<CoarseningFit, RangeError> {
    let usable = |x: &Measures| x.t > 0.0 && omega.of(x) > 0.0 && x.length_sk.is_finite();
    // End: the last usable snapshot below the length limit, searching only up to the first
    // snapshot that exceeds it (a pattern that comes back below after saturating is not coarsening).
    let mut last = None;
    for (i, x) in m.iter().enumerate() {
        if x.t <= 0.0 {
            continue;
        }
        if x.length_sk.is_finite() && x.length_sk > length_limit {
            break;
        }
        if usable(x) {
            last = Some(i);
        }
    }
    let last = last.ok_or(RangeError::Empty { length_limit })?;
    // Start: walk back from the end while Ω keeps increasing going backwards.
    let mut first = last;
    while first > 0 && usable(&m[first - 1]) && omega.of(&m[first - 1]) > omega.of(&m[first]) {
        first -= 1;
    }
    let n = last - first + 1;
    let pts = |f: &dyn Fn(&Measures) -> f64| -> Vec<(f64, f64)> {
        m[first..=last].iter().map(|x| (x.t, f(x))).collect()
    };
    let fitted = fit_power_law(&pts(&|x| omega.of(x))).ok_or(RangeError::TooFew {
        n,
        t_min: m[first].t,
        t_max: m[last].t,
        length_limit,
        omega,
    })?;
    Ok(CoarseningFit {
        first,
        last,
        t_min: m[first].t,
        t_max: m[last].t,
        decades: (m[last].t / m[first].t).log10(),
        omega_measure: omega,
        omega: fitted,
        contour: fit_power_law(&pts(&|x| x.omega_contour)),
        length_sk: fit_power_law(&pts(&|x| x.length_sk)),
    })
}

/// Effective exponents d ln y / d ln t: least-squares slopes over sliding windows of
/// `window_decades` in t, one window starting at each snapshot from `from` on (indices into `m`,
/// sorted by t), for the measure `f`. Returns `(√(t_lo·t_hi), slope)` for every window with at least
/// three usable points (t > 0, y > 0) that fits inside the data.
pub fn local_exponents(
    m: &[Measures],
    from: usize,
    window_decades: f64,
    f: impl Fn(&Measures) -> f64,
) -> Vec<(f64, f64)> {
    let ratio = 10f64.powf(window_decades);
    let t_last = m.last().map_or(0.0, |x| x.t);
    let mut out = Vec::new();
    for i in from..m.len() {
        let t0 = m[i].t;
        if t0 <= 0.0 || t0 * ratio > t_last * (1.0 + 1e-9) {
            continue;
        }
        let pts: Vec<(f64, f64)> = m[i..]
            .iter()
            .take_while(|x| x.t <= t0 * ratio * (1.0 + 1e-9))
            .map(|x| (x.t, f(x)))
            .filter(|p| p.1 > 0.0 && p.1.is_finite())
            .collect();
        if let Some(fit) = fit_power_law(&pts) {
            let t1 = pts.last().map_or(t0, |p| p.0);
            out.push(((pts[0].0 * t1).sqrt(), fit.exponent));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Synthetic run: Ω rises to a peak at t = 30, then Ω = 6000 t^(−1/3) with a bump; ℓ = 2 t^(1/3).
    fn synthetic() -> Vec<Measures> {
        let mut m = vec![Measures {
            t: 0.0,
            omega_canny: 0.0,
            omega_contour: 0.0,
            length_sk: f64::INFINITY,
        }];
        for i in 0..40 {
            let t = 5.0 * 10f64.powf(i as f64 / 10.0);
            let omega = if t < 20.0 {
                0.0
            } else if t < 31.0 {
                2000.0 * (t / 20.0)
            } else {
                9000.0 * t.powf(-1.0 / 3.0)
            };
            m.push(Measures {
                t,
                omega_canny: omega,
                omega_contour: 1.05 * omega,
                length_sk: 2.0 * t.powf(1.0 / 3.0),
            });
        }
        m
    }

    #[test]
    fn range_starts_after_the_peak_and_ends_at_the_length_limit() {
        let m = synthetic();
        let f = fit_coarsening(&m, 40.0, Omega::Canny).unwrap();
        // Peak: the last rising point is t = 5·10^0.8 ≈ 31.5 > 31, which is on the power law.
        assert!((f.t_min - 5.0 * 10f64.powf(0.8)).abs() < 1e-9, "{f:?}");
        // ℓ = 2 t^(1/3) ≤ 40 → t ≤ 8000: the last grid time below is 5·10^3.2 ≈ 7924.
        assert!((f.t_max - 5.0 * 10f64.powf(3.2)).abs() < 1e-6, "{f:?}");
        assert!((f.omega.exponent + 1.0 / 3.0).abs() < 1e-12);
        assert!((f.contour.unwrap().exponent + 1.0 / 3.0).abs() < 1e-12);
        assert!((f.length_sk.unwrap().exponent - 1.0 / 3.0).abs() < 1e-12);
        assert!((f.decades - 2.4).abs() < 1e-9);
    }

    #[test]
    fn the_contour_measure_can_be_omega() {
        // As in 3D: no Canny (NaN), the isosurface area with a rise at t ≈ 500 of its own.
        let mut m = synthetic();
        for x in &mut m {
            x.omega_canny = f64::NAN;
        }
        let f = fit_coarsening(&m, 40.0, Omega::Contour).unwrap();
        assert_eq!(f.omega_measure, Omega::Contour);
        assert!((f.t_min - 5.0 * 10f64.powf(0.8)).abs() < 1e-9, "{f:?}");
        assert!((f.omega.exponent + 1.0 / 3.0).abs() < 1e-12, "{f:?}");
        let k = m.iter().position(|x| (x.t - 500.0).abs() < 1e-6).unwrap();
        m[k].omega_contour *= 1.5;
        let f = fit_coarsening(&m, 40.0, Omega::Contour).unwrap();
        assert_eq!(f.first, k, "the start follows the contour's ordering");
        // Canny as Ω finds nothing to fit on such a run.
        assert_eq!(
            fit_coarsening(&m, 40.0, Omega::Canny).unwrap_err(),
            RangeError::Empty { length_limit: 40.0 }
        );
    }

    #[test]
    fn a_late_rise_moves_the_start_after_it() {
        let mut m = synthetic();
        // A bump at t ≈ 500 (index with t = 5·10^2): the decreasing run starts after it.
        let k = m.iter().position(|x| (x.t - 500.0).abs() < 1e-6).unwrap();
        m[k].omega_canny *= 1.5;
        let f = fit_coarsening(&m, 40.0, Omega::Canny).unwrap();
        assert_eq!(f.first, k);
    }

    #[test]
    fn local_exponents_follow_a_changing_slope() {
        // y = t^(-1/2) up to t = 100, then t^(-1/4) (continuous): windows inside each part see it.
        let m: Vec<Measures> = (0..41)
            .map(|i| {
                let t = 10f64.powf(i as f64 / 10.0);
                let y = if t <= 100.0 {
                    t.powf(-0.5)
                } else {
                    0.1 * (t / 100.0).powf(-0.25)
                };
                Measures {
                    t,
                    omega_canny: y,
                    omega_contour: y,
                    length_sk: 1.0,
                }
            })
            .collect();
        let loc = local_exponents(&m, 0, 0.5, |x| x.omega_canny);
        assert_eq!(
            loc.len(),
            36,
            "windows of 6 points starting at t = 1 .. 10^3.5"
        );
        assert!((loc[0].0 - 10f64.powf(0.25)).abs() < 1e-9);
        assert!((loc[0].1 + 0.5).abs() < 1e-9);
        assert!((loc[35].1 + 0.25).abs() < 1e-9);
    }

    #[test]
    fn too_few_snapshots_is_an_error() {
        let m = synthetic();
        match fit_coarsening(&m, 7.0, Omega::Canny) {
            Err(RangeError::TooFew { n, .. }) => assert!(n < 3),
            other => panic!("{other:?}"),
        }
        match fit_coarsening(&m[..1], 40.0, Omega::Canny) {
            Err(RangeError::Empty { .. }) => {}
            other => panic!("{other:?}"),
        }
    }
}
