//! `[time]`: the end time and the scheme. `scheme` chooses the variant; each takes its own keys.
//! Left out, the scheme is `"auto"` with adaptive steps of order 2, as in the shipped scenes, so
//! a `[time]` table with only `t_end` runs.

use super::sections::{de, fields_of, sort, Layout, Source, Variant};
use crate::bad_input;
use crate::error::Result;
use crate::validate::{non_negative, positive};
use serde::{Deserialize, Serialize};
use toml::Table;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimeConfig {
    #[serde(flatten)]
    pub scheme: Scheme,
    pub t_end: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "scheme", rename_all = "snake_case")]
pub enum Scheme {
    /// The paper's forward Euler with a fixed step.
    Explicit(ExplicitConfig),
    /// Linearly-stabilised semi-implicit (order 1 or SBDF2), fixed or adaptive steps.
    SemiImplicit(SemiImplicitConfig),
    /// Convex splitting for logarithmic free energies: the entropy and κ implicit (Newton), the
    /// concave part explicit; positive and energy-stable at any step.
    ConvexSplitting(StepControl),
    /// Chosen at scene build from the phase diagram (`integrate::auto`): the semi-implicit
    /// scheme with this step control (and `stabilization`, if given), or convex splitting with
    /// the same step control for a deep quench of a logarithmic free energy.
    Auto(SemiImplicitConfig),
}

impl Scheme {
    /// The step control convex splitting runs with: its own, or auto's (which picks it where the
    /// stabilised schemes fail); `None` for the explicit and semi-implicit schemes.
    pub fn convex_splitting_control(&self) -> Option<&StepControl> {
        match self {
            Scheme::ConvexSplitting(s) => Some(s),
            Scheme::Auto(a) => Some(&a.step),
            Scheme::Explicit(_) | Scheme::SemiImplicit(_) => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct ExplicitConfig {
    pub dt: f64,
}

/// Step control of the implicit schemes: their order, and a fixed or an adaptive step (the
/// default).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct StepControl {
    /// 1 (backward Euler) or 2 (BDF2).
    #[serde(default = "two")]
    pub order: u8,
    #[serde(default = "yes")]
    pub adaptive: bool,
    /// The fixed step; the first step of an adaptive run if `dt_initial` is absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Local error tolerance, relative to the pattern (see integrate::controller).
    #[serde(default = "default_tol")]
    pub tol: f64,
    #[serde(default = "default_dt_min")]
    pub dt_min: f64,
    #[serde(default = "default_dt_max")]
    pub dt_max: f64,
    /// The first step of an adaptive run: `dt` if given, else [`DEFAULT_DT_INITIAL`]. Filled in
    /// when the scene is read, so the recorded scene names it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt_initial: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SemiImplicitConfig {
    #[serde(flatten)]
    pub step: StepControl,
    /// Linear stabilisation S; absent = derived from f0'' over the range c takes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stabilization: Option<f64>,
}

#[derive(Deserialize)]
struct StabilizationKey {
    stabilization: Option<f64>,
}

fn two() -> u8 {
    2
}
fn yes() -> bool {
    true
}
/// The first adaptive step when neither `dt_initial` nor `dt` is given (the shipped scenes'
/// value, which the controller grows from within a few steps).
pub const DEFAULT_DT_INITIAL: f64 = 0.01;
/// Chosen by the accuracy study: the pattern at t = 50 within 1 % of explicit Δt = 0.001.
fn default_tol() -> f64 {
    5e-6
}
fn default_dt_min() -> f64 {
    1e-8
}
fn default_dt_max() -> f64 {
    f64::INFINITY
}

#[derive(Deserialize)]
struct TimeKeys {
    t_end: f64,
}

/// The shortest run: output times are resolved to 1e-9.
const MIN_T_END: f64 = 1e-6;

const TAGS: [&str; 4] = ["explicit", "semi_implicit", "convex_splitting", "auto"];

impl TimeConfig {
    pub(crate) fn from_table(
        table: Table,
        src: &Source,
        notes: &mut Vec<String>,
    ) -> Result<TimeConfig> {
        let stabilised = |tag| {
            let mut v = Variant::new(tag, fields_of::<StepControl>());
            v.keys.extend(fields_of::<StabilizationKey>());
            v
        };
        let variants = [
            Variant::new(TAGS[0], fields_of::<ExplicitConfig>()),
            stabilised(TAGS[1]),
            Variant::new(TAGS[2], fields_of::<StepControl>()),
            stabilised(TAGS[3]),
        ];
        let layout = Layout {
            section: "time",
            tag: Some("scheme"),
            common: fields_of::<TimeKeys>(),
            variants: &variants,
        };
        let mut table = table;
        // `scheme` may be left out: auto.
        table
            .entry("scheme")
            .or_insert_with(|| toml::Value::String(TAGS[3].into()));
        let sorted = sort(table, &layout, src, notes)?;
        let context = match sorted.variant {
            0 => format!(" for time.scheme = \"{}\" (its fixed step)", TAGS[0]),
            v => format!(" for time.scheme = \"{}\"", TAGS[v]),
        };
        let t = sorted.table;
        let keys: TimeKeys = de(t.clone(), "time", &context, src)?;
        // An implicit scheme's step control, with the first adaptive step filled in.
        let step = |t: Table, notes: &mut Vec<String>| -> Result<StepControl> {
            let given = t.contains_key("adaptive");
            let mut step: StepControl = de(t, "time", &context, src)?;
            if let (false, Some(dt)) = (given, step.dt) {
                let role = match step.dt_initial {
                    None => format!("{dt} is the first"),
                    Some(d) => format!("it is not used (the first is time.dt_initial = {d})"),
                };
                notes.push(format!(
                    "key `time.dt`{} = {dt} with `time.adaptive` left out: the steps are adaptive (the default) and {role}; give `time.adaptive = false` for a fixed step",
                    src.locate("time.dt")
                ));
            }
            if step.adaptive && step.dt_initial.is_none() {
                step.dt_initial = Some(step.first_step());
            }
            Ok(step)
        };
        let scheme = match sorted.variant {
            0 => Scheme::Explicit(de(t, "time", &context, src)?),
            2 => Scheme::ConvexSplitting(step(t, notes)?),
            v => {
                let s: StabilizationKey = de(t.clone(), "time", &context, src)?;
                let params = SemiImplicitConfig {
                    step: step(t, notes)?,
                    stabilization: s.stabilization,
                };
                if v == 1 {
                    Scheme::SemiImplicit(params)
                } else {
                    Scheme::Auto(params)
                }
            }
        };
        Ok(TimeConfig {
            scheme,
            t_end: keys.t_end,
        })
    }

    pub(crate) fn is_explicit(&self) -> bool {
        matches!(self.scheme, Scheme::Explicit(_))
    }

    pub(crate) fn validate(&self) -> Result<()> {
        // Output times closer than 1e-9 (of max(t, 1)) are one time: a shorter run would have
        // its end merged with t = 0.
        if !(positive(self.t_end, "time.t_end")? >= MIN_T_END) {
            return Err(bad_input!(
                "key `time.t_end` = {}: must be at least {MIN_T_END:e}",
                self.t_end
            ));
        }
        match &self.scheme {
            Scheme::Explicit(e) => {
                let dt = positive(e.dt, "time.dt")?;
                if self.t_end / dt > 1e12 {
                    return Err(bad_input!(
                        "keys `time.t_end` / `time.dt` = {:.3e} steps: too many",
                        self.t_end / dt
                    ));
                }
                Ok(())
            }
            Scheme::ConvexSplitting(step) => step.validate("convex-splitting"),
            Scheme::SemiImplicit(s) | Scheme::Auto(s) => {
                s.step.validate(if matches!(self.scheme, Scheme::Auto(_)) {
                    "time.scheme = \"auto\""
                } else {
                    "semi-implicit"
                })?;
                if let Some(v) = s.stabilization {
                    non_negative(v, "time.stabilization")?;
                }
                Ok(())
            }
        }
    }
}

impl StepControl {
    /// The first step of an adaptive run: `dt_initial`, else `dt`, else the default.
    pub fn first_step(&self) -> f64 {
        self.dt_initial.or(self.dt).unwrap_or(DEFAULT_DT_INITIAL)
    }

    /// `scheme` names the scheme in messages.
    fn validate(&self, scheme: &str) -> Result<()> {
        if !matches!(self.order, 1 | 2) {
            return Err(bad_input!(
                "key `time.order` = {}: must be 1 or 2",
                self.order
            ));
        }
        if let Some(dt) = self.dt {
            positive(dt, "time.dt")?;
        }
        if !self.adaptive && self.dt.is_none() {
            return Err(bad_input!(
                "key `time.dt` is required for a {scheme} run with `time.adaptive = false` (a fixed step); leave `time.adaptive` out for adaptive steps"
            ));
        }
        if self.adaptive {
            positive(self.tol, "time.tol")?;
            positive(self.dt_min, "time.dt_min")?;
            if !(self.dt_max > self.dt_min) || self.dt_max.is_nan() {
                return Err(bad_input!(
                    "key `time.dt_max` = {}: must exceed time.dt_min = {}",
                    self.dt_max,
                    self.dt_min
                ));
            }
            if let Some(d) = self.dt_initial {
                positive(d, "time.dt_initial")?;
            }
        }
        Ok(())
    }
}
