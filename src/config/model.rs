//! `[model]`: the physics of a scene — a free energy with its gradient coefficient and mobility.
//! `free_energy` chooses the variant; each free energy's own keys are its struct in `model/`.

use super::sections::{de, fields_of, sort, Layout, Source, Variant};
use crate::error::Result;
use crate::model::{self, FreeEnergy};
use crate::validate::positive;
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

/// The model of a scene. One variant today; a two-field model (two κ, a mobility matrix) is
/// another.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ModelConfig {
    /// One concentration field c with a binary free energy.
    Binary(BinaryModel),
}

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
        let variants = FreeEnergyConfig::variants(binary);
        let layout = Layout {
            section: "model",
            tag: Some("free_energy"),
            common: &[],
            variants: &variants,
        };
        let sorted = sort(table, &layout, src, notes)?;
        let tag = variants[sorted.variant].tag;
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

    /// f0 of the (binary) model.
    pub fn free_energy(&self) -> &dyn FreeEnergy {
        match self {
            ModelConfig::Binary(m) => m.free_energy.get(),
        }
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
        }
    }
}
