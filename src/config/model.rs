//! `[model]`: the physics of a scene — a free energy with its gradient coefficient and mobility.
//! `free_energy` chooses the variant; each free energy's own keys are its struct in `model/`.

use super::sections::{de, fields_of, sort, Layout, Source, Variant};
use crate::error::Result;
use crate::model::{self, Composition, FloryHugginsTernary, FreeEnergy};
use crate::validate::{finite, non_negative, positive};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

/// The model of a scene: one field with a binary free energy, or two fields (φ_P, φ_N) with the
/// ternary Flory–Huggins free energy (`free_energy = "flory_huggins_ternary"`).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ModelConfig {
    /// One concentration field c with a binary free energy.
    Binary(BinaryModel),
    /// Polymer, solvent, non-solvent: two independent fields (φ_P, φ_N), φ_S = 1 − φ_P − φ_N.
    Ternary(TernaryModel),
}

/// The tag of the ternary model.
pub const TERNARY_TAG: &str = "flory_huggins_ternary";

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BinaryModel {
    #[serde(flatten)]
    pub free_energy: FreeEnergyConfig,
    /// Gradient-energy coefficient κ.
    pub kappa: f64,
    pub mobility: Mobility,
}

/// The mobility M of Eq. 15; the SPH form (the seed's Eq. 17) pairs it as (M_i + M_j).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mobility {
    /// `mobility = 1.0`: the same M everywhere.
    Constant(f64),
    /// `mobility = { kind = "degenerate", m0 = 1.0 }`: M(c) = m0 c(1−c), the usual choice for
    /// polymer solutions; it vanishes in the pure phases, so transport runs along interfaces.
    Degenerate { m0: f64 },
}

/// The table forms of `model.mobility`, tagged by `kind`.
#[derive(Deserialize)]
struct ConstantKeys {
    value: f64,
}

#[derive(Deserialize)]
struct DegenerateKeys {
    m0: f64,
}

/// A bare number stays the constant; every other form is the `kind`-tagged table.
impl Serialize for Mobility {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        match *self {
            Mobility::Constant(m) => s.serialize_f64(m),
            Mobility::Degenerate { m0 } => {
                let mut t = s.serialize_struct("Mobility", 2)?;
                t.serialize_field("kind", "degenerate")?;
                t.serialize_field("m0", &m0)?;
                t.end()
            }
        }
    }
}

impl Mobility {
    /// `model.mobility` from its TOML value: a number, or a table with `kind`.
    fn from_value(value: Value, src: &Source, notes: &mut Vec<String>) -> Result<Mobility> {
        const KEY: &str = "model.mobility";
        let table = match value {
            Value::Float(m) => return Ok(Mobility::Constant(m)),
            Value::Integer(m) => return Ok(Mobility::Constant(m as f64)),
            Value::Table(t) => t,
            other => {
                return Err(crate::bad_input!(
                    "key `{KEY}`{} = {other}: expected a number (a constant M) or a table {{ kind = \"degenerate\", m0 = ... }}",
                    src.locate(KEY)
                ))
            }
        };
        let variants = [
            Variant::new("constant", fields_of::<ConstantKeys>()),
            Variant::new("degenerate", fields_of::<DegenerateKeys>()),
        ];
        let chosen = table
            .get("kind")
            .and_then(Value::as_str)
            .and_then(|k| variants.iter().position(|v| v.tag == k));
        // A missing or unknown kind is reported by `sort` with the kinds that exist. With a
        // known kind, only its own keys are offered: a key of the other kind is refused, not
        // ignored, since nothing like `--set` can leave it behind in an inline table.
        let offered = match chosen {
            Some(i) => &variants[i..=i],
            None => &variants[..],
        };
        let layout = Layout {
            section: KEY,
            tag: Some("kind"),
            common: &[],
            variants: offered,
        };
        let sorted = sort(table, &layout, src, notes)?;
        let tag = offered[sorted.variant].tag;
        let context = format!(" for {KEY}.kind = \"{tag}\"");
        Ok(match tag {
            "constant" => {
                Mobility::Constant(de::<ConstantKeys>(sorted.table, KEY, &context, src)?.value)
            }
            _ => Mobility::Degenerate {
                m0: de::<DegenerateKeys>(sorted.table, KEY, &context, src)?.m0,
            },
        })
    }

    fn validate(&self) -> Result<()> {
        match *self {
            Mobility::Constant(m) => positive(m, "model.mobility").map(drop),
            Mobility::Degenerate { m0 } => positive(m0, "model.mobility.m0").map(drop),
        }
    }

    /// M(c). The degenerate form is clipped to 0 outside [0, 1] (a polynomial f0 lets c
    /// overshoot slightly), so no pair ever gets a negative, anti-diffusive weight.
    #[inline]
    pub fn at(&self, c: f64) -> f64 {
        match *self {
            Mobility::Constant(m) => m,
            Mobility::Degenerate { m0 } => m0 * (c * (1.0 - c)).max(0.0),
        }
    }

    /// The largest M over the admissible c: the constant M, or m0/4 at c = ½. The implicit part
    /// of the semi-implicit scheme uses it as its reference mobility.
    pub fn reference(&self) -> f64 {
        match *self {
            Mobility::Constant(m) => m,
            Mobility::Degenerate { m0 } => 0.25 * m0,
        }
    }

    pub fn is_constant(&self) -> bool {
        matches!(self, Mobility::Constant(_))
    }
}

/// The ternary model: the free energy (its keys `n_p, n_s, n_n, chi_ps, chi_pn, chi_sn`), the
/// gradient coefficients of φ_P and φ_N (no cross term: the gradient energy is
/// κ_P/2 |∇φ_P|² + κ_N/2 |∇φ_N|²), and the 2×2 mobility of the independent fields.
#[derive(Clone, Debug, PartialEq)]
pub struct TernaryModel {
    pub free_energy: FloryHugginsTernary,
    pub kappa_p: f64,
    pub kappa_n: f64,
    pub mobility: TernaryMobility,
    pub noise: ThermalNoiseConfig,
}

/// The thermal (Cahn–Hilliard–Cook) noise of a ternary model; see `integrate::thermal_noise`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThermalNoiseConfig {
    /// ε, `model.noise`: the site volume over the particle volume; 0 (the default) for the
    /// mean-field model.
    pub strength: f64,
    /// The random stream, `model.noise_seed`.
    pub seed: u64,
    /// `model.noise_cap` = k: at each particle the noise's standard deviation of each fraction is
    /// at most 1/k of that fraction; 0 (the default) for none.
    pub cap: f64,
}

/// The Onsager matrix M of the independent fields (φ_P, φ_N): the fluxes are
/// J_a = −Σ_b M_ab ∇μ_b with the exchange potentials μ_b. Symmetric positive semi-definite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TernaryMobility {
    /// `mobility = m`: M = m I.
    Scalar(f64),
    /// `mobility = [[M_PP, M_PN], [M_NP, M_NN]]`: a constant matrix.
    Matrix([[f64; 2]; 2]),
    /// `mobility_p = m_P, mobility_n = m_N`: the polymer's and the small molecules' (solvent and
    /// non-solvent alike) mobilities in M_ab = m_a φ_a δ_ab − m_a φ_a m_b φ_b / Σ_k m_k φ_k, the
    /// (P, N) block of the three-component matrix whose rows sum to zero (k over P, S, N,
    /// m_S = m_N). It is symmetric positive semi-definite for every composition.
    Composition { m_p: f64, m_n: f64 },
}

impl TernaryMobility {
    /// M at composition c.
    pub fn at(&self, c: &Composition) -> [[f64; 2]; 2] {
        match *self {
            TernaryMobility::Scalar(m) => [[m, 0.0], [0.0, m]],
            TernaryMobility::Matrix(m) => m,
            TernaryMobility::Composition { m_p, m_n } => {
                let (xp, xn) = (m_p * c.p.max(0.0), m_n * c.n.max(0.0));
                let total = xp + xn + m_n * c.s.max(0.0);
                if !(total > 0.0) {
                    return [[0.0; 2]; 2];
                }
                [
                    [xp - xp * xp / total, -xp * xn / total],
                    [-xp * xn / total, xn - xn * xn / total],
                ]
            }
        }
    }

    fn validate(&self) -> Result<()> {
        match *self {
            TernaryMobility::Scalar(m) => positive(m, "model.mobility").map(drop),
            TernaryMobility::Matrix(m) => {
                for (i, row) in m.iter().enumerate() {
                    for (j, &v) in row.iter().enumerate() {
                        finite(v, &format!("model.mobility[{i}][{j}]"))?;
                    }
                }
                let scale = m[0][0].abs().max(m[1][1].abs()).max(m[0][1].abs());
                let ev = model::symmetric_eigenvalues([[m[0][0], m[0][1]], [m[0][1], m[1][1]]]);
                let symmetric = (m[0][1] - m[1][0]).abs() <= 1e-12 * scale;
                if !symmetric || ev[0] < -1e-12 * scale || !(ev[1] > 0.0) {
                    return Err(crate::bad_input!(
                        "key `model.mobility` = [[{}, {}], [{}, {}]]: the mobility matrix must be symmetric positive semi-definite and not zero (M_PN = M_NP, M_PP ≥ 0, M_NN ≥ 0, M_PP M_NN ≥ M_PN²){}",
                        m[0][0],
                        m[0][1],
                        m[1][0],
                        m[1][1],
                        if symmetric {
                            format!("; its eigenvalues are {:.6} and {:.6}", ev[0], ev[1])
                        } else {
                            "; it is not symmetric".to_string()
                        }
                    ));
                }
                Ok(())
            }
            TernaryMobility::Composition { m_p, m_n } => {
                positive(m_p, "model.mobility_p")?;
                positive(m_n, "model.mobility_n")?;
                Ok(())
            }
        }
    }
}

/// The keys a ternary model takes besides its free energy's.
#[derive(Deserialize)]
struct TernaryKeys {
    kappa_p: f64,
    kappa_n: f64,
    /// A number or a 2×2 matrix: read by `TernaryModel::from_table`.
    #[serde(default)]
    mobility: Option<Value>,
    #[serde(default)]
    mobility_p: Option<f64>,
    #[serde(default)]
    mobility_n: Option<f64>,
    #[serde(default)]
    noise: f64,
    #[serde(default = "default_noise_seed")]
    noise_seed: u64,
    #[serde(default)]
    noise_cap: f64,
}

fn default_noise_seed() -> u64 {
    1
}

/// How a ternary model is recorded: the free energy's tag and keys, then its own.
#[derive(Serialize)]
struct TernaryRecord<'a> {
    free_energy: &'static str,
    #[serde(flatten)]
    energy: &'a FloryHugginsTernary,
    kappa_p: f64,
    kappa_n: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    mobility: Option<MobilityValue>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mobility_p: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mobility_n: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    noise: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    noise_seed: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    noise_cap: Option<f64>,
}

#[derive(Serialize)]
#[serde(untagged)]
enum MobilityValue {
    Scalar(f64),
    Matrix([[f64; 2]; 2]),
}

impl Serialize for TernaryModel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let (mobility, mobility_p, mobility_n) = match self.mobility {
            TernaryMobility::Scalar(m) => (Some(MobilityValue::Scalar(m)), None, None),
            TernaryMobility::Matrix(m) => (Some(MobilityValue::Matrix(m)), None, None),
            TernaryMobility::Composition { m_p, m_n } => (None, Some(m_p), Some(m_n)),
        };
        let noise = self.noise;
        TernaryRecord {
            free_energy: TERNARY_TAG,
            energy: &self.free_energy,
            kappa_p: self.kappa_p,
            kappa_n: self.kappa_n,
            mobility,
            mobility_p,
            mobility_n,
            noise: (noise.strength > 0.0).then_some(noise.strength),
            noise_seed: (noise.strength > 0.0).then_some(noise.seed),
            noise_cap: (noise.strength > 0.0 && noise.cap > 0.0).then_some(noise.cap),
        }
        .serialize(s)
    }
}

impl TernaryModel {
    fn from_table(table: Table, src: &Source) -> Result<TernaryModel> {
        let context = format!(" for model.free_energy = \"{TERNARY_TAG}\"");
        let keys: TernaryKeys = de(table.clone(), "model", &context, src)?;
        let free_energy: FloryHugginsTernary = de(table, "model", &context, src)?;
        const KEY: &str = "model.mobility";
        let forms = "a number m (M = m·I), a symmetric positive semi-definite 2×2 matrix [[M_PP, M_PN], [M_NP, M_NN]], or, instead of it, `model.mobility_p` and `model.mobility_n` (the composition-dependent form)";
        let mobility = match (keys.mobility, keys.mobility_p, keys.mobility_n) {
            (Some(v), None, None) => match v {
                Value::Float(m) => TernaryMobility::Scalar(m),
                Value::Integer(m) => TernaryMobility::Scalar(m as f64),
                Value::Array(rows) => {
                    let number = |v: &Value| match v {
                        Value::Float(x) => Some(*x),
                        Value::Integer(x) => Some(*x as f64),
                        _ => None,
                    };
                    let m: Option<Vec<[f64; 2]>> = rows
                        .iter()
                        .map(|r| match r.as_array().map(|r| r.as_slice()) {
                            Some([a, b]) => Some([number(a)?, number(b)?]),
                            _ => None,
                        })
                        .collect();
                    match m.as_deref() {
                        Some([r0, r1]) => TernaryMobility::Matrix([*r0, *r1]),
                        _ => {
                            return Err(crate::bad_input!(
                                "key `{KEY}`{} = {}: expected {forms}",
                                src.locate(KEY),
                                Value::Array(rows)
                            ))
                        }
                    }
                }
                other => {
                    return Err(crate::bad_input!(
                        "key `{KEY}`{} = {other}: expected {forms}",
                        src.locate(KEY)
                    ))
                }
            },
            (None, Some(m_p), Some(m_n)) => TernaryMobility::Composition { m_p, m_n },
            (Some(_), _, _) => {
                return Err(crate::bad_input!(
                    "key `{KEY}`{} and `model.mobility_p`/`model.mobility_n` are both given: give either a constant `{KEY}` or `model.mobility_p` and `model.mobility_n` (the composition-dependent form)",
                    src.locate(KEY)
                ))
            }
            (None, Some(_), None) => {
                return Err(crate::bad_input!(
                    "key `model.mobility_n` is required with `model.mobility_p`{context}: the composition-dependent mobility takes both (polymer and small molecules)"
                ))
            }
            (None, None, Some(_)) => {
                return Err(crate::bad_input!(
                    "key `model.mobility_p` is required with `model.mobility_n`{context}: the composition-dependent mobility takes both (polymer and small molecules)"
                ))
            }
            (None, None, None) => {
                return Err(crate::bad_input!(
                    "key `{KEY}` is required{context}: {forms}"
                ))
            }
        };
        Ok(TernaryModel {
            free_energy,
            kappa_p: keys.kappa_p,
            kappa_n: keys.kappa_n,
            mobility,
            noise: ThermalNoiseConfig {
                strength: keys.noise,
                seed: keys.noise_seed,
                cap: keys.noise_cap,
            },
        })
    }

    fn validate(&self) -> Result<()> {
        self.free_energy.validate()?;
        positive(self.kappa_p, "model.kappa_p")?;
        positive(self.kappa_n, "model.kappa_n")?;
        non_negative(self.noise.strength, "model.noise")?;
        non_negative(self.noise.cap, "model.noise_cap")?;
        self.mobility.validate()
    }
}

/// The keys a binary model takes besides its free energy's.
#[derive(Deserialize)]
struct BinaryKeys {
    kappa: f64,
    /// A number or a table: read by `Mobility::from_value`.
    mobility: Value,
}

/// Declares the binary free energies: each is a struct of `model/` with `validate()` and an
/// implementation of `FreeEnergy`, named here once with its `free_energy = "..."` tag.
macro_rules! free_energies {
    ($($variant:ident => $tag:literal),* $(,)?) => {
        #[derive(Clone, Debug, PartialEq, Serialize)]
        #[serde(tag = "free_energy")]
        pub enum FreeEnergyConfig {
            $( #[serde(rename = $tag)] $variant(model::$variant), )*
        }

        impl FreeEnergyConfig {
            /// The tags and the keys of each variant.
            fn variants(extra: &[&'static str]) -> Vec<Variant> {
                vec![$( {
                    let mut v = Variant::new($tag, fields_of::<model::$variant>());
                    v.keys.extend(extra);
                    v
                }, )*]
            }

            fn from_table(tag: &str, table: Table, src: &Source) -> Result<FreeEnergyConfig> {
                let context = format!(" for model.free_energy = \"{tag}\"");
                match tag {
                    $( $tag => Ok(FreeEnergyConfig::$variant(de(table, "model", &context, src)?)), )*
                    _ => Err(crate::bad_input!("key `model.free_energy` = \"{tag}\": unknown")),
                }
            }

            /// f0 itself.
            pub fn get(&self) -> &dyn FreeEnergy {
                match self {
                    $( FreeEnergyConfig::$variant(e) => e, )*
                }
            }

            /// f0 as the scene holds it.
            pub(crate) fn boxed(&self) -> Box<dyn FreeEnergy> {
                match self {
                    $( FreeEnergyConfig::$variant(e) => Box::new(e.clone()), )*
                }
            }

            fn validate(&self) -> Result<()> {
                match self {
                    $( FreeEnergyConfig::$variant(e) => e.validate(), )*
                }
            }
        }
    };
}

free_energies! {
    RegularSolution => "regular_solution",
    FloryHuggins => "flory_huggins",
    DoubleWell => "double_well",
}

impl ModelConfig {
    pub(crate) fn from_table(
        table: Table,
        src: &Source,
        notes: &mut Vec<String>,
    ) -> Result<ModelConfig> {
        let binary = fields_of::<BinaryKeys>();
        let mut variants = FreeEnergyConfig::variants(binary);
        let mut ternary = Variant::new(TERNARY_TAG, fields_of::<FloryHugginsTernary>());
        ternary.keys.extend(fields_of::<TernaryKeys>());
        variants.push(ternary);
        let layout = Layout {
            section: "model",
            tag: Some("free_energy"),
            common: &[],
            variants: &variants,
        };
        let sorted = sort(table, &layout, src, notes)?;
        let tag = variants[sorted.variant].tag;
        if tag == TERNARY_TAG {
            return Ok(ModelConfig::Ternary(TernaryModel::from_table(
                sorted.table,
                src,
            )?));
        }
        let keys: BinaryKeys = de(
            sorted.table.clone(),
            "model",
            &format!(" for model.free_energy = \"{tag}\""),
            src,
        )?;
        Ok(ModelConfig::Binary(BinaryModel {
            free_energy: FreeEnergyConfig::from_table(tag, sorted.table, src)?,
            kappa: keys.kappa,
            mobility: Mobility::from_value(keys.mobility, src, notes)?,
        }))
    }

    /// f0 of a binary model; `None` for the ternary one.
    pub fn free_energy(&self) -> Option<&dyn FreeEnergy> {
        match self {
            ModelConfig::Binary(m) => Some(m.free_energy.get()),
            ModelConfig::Ternary(_) => None,
        }
    }

    /// The ternary model, if this is one.
    pub fn ternary(&self) -> Option<&TernaryModel> {
        match self {
            ModelConfig::Ternary(m) => Some(m),
            ModelConfig::Binary(_) => None,
        }
    }

    pub fn is_ternary(&self) -> bool {
        matches!(self, ModelConfig::Ternary(_))
    }

    pub(crate) fn validate(&self) -> Result<()> {
        match self {
            ModelConfig::Binary(m) => {
                positive(m.kappa, "model.kappa")?;
                m.mobility.validate()?;
                m.free_energy.validate()?;
                if let (Mobility::Degenerate { .. }, FreeEnergyConfig::DoubleWell(w)) =
                    (m.mobility, &m.free_energy)
                {
                    if w.c_alpha < 0.0 || w.c_beta > 1.0 {
                        return Err(crate::bad_input!(
                            "key `model.mobility` = {{ kind = \"degenerate\" }}: m0 c(1−c) vanishes at c = 0 and 1, but the double well's phases c_alpha = {}, c_beta = {} lie outside [0, 1]; use a constant mobility or wells within [0, 1]",
                            w.c_alpha,
                            w.c_beta
                        ));
                    }
                }
                Ok(())
            }
            ModelConfig::Ternary(m) => m.validate(),
        }
    }
}
