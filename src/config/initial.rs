//! `[initial]`: the field at t = 0. `kind` chooses the variant; each takes its own keys.

use super::sections::{de, fields_of, sort, Layout, Source, Variant};
use crate::bad_input;
use crate::error::Result;
use crate::validate::{finite, non_negative};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use toml::Table;

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum InitialConfig {
    /// c0 plus uniform noise in [−amplitude, amplitude].
    UniformNoise(UniformNoise),
    /// Bands from the bottom up along the last axis (the membrane scene), each uniform plus
    /// noise.
    Layers(Layers),
    /// A CSV with header `x,y,c` (3D: `x,y,z,c`; ternary: `x,y,phi_p,phi_n`), one row per
    /// particle, matched by position.
    File(InitialFile),
    /// Ternary: `phi = [φ_P, φ_N]` plus independent uniform noise in [−amplitude, amplitude] on
    /// each of φ_P and φ_N (so φ_S varies by up to 2·amplitude).
    #[serde(rename = "uniform_noise")]
    TernaryUniformNoise(TernaryUniformNoise),
    /// Ternary: horizontal bands, each `phi = [φ_P, φ_N]` plus noise as for `uniform_noise`.
    #[serde(rename = "layers")]
    TernaryLayers(TernaryLayers),
    /// Concentric regions about the box's centre, from the inside out, each uniform plus noise:
    /// the layers of a hollow fibre's cross-section.
    Rings(Rings),
    /// Ternary: concentric regions, each `phi = [φ_P, φ_N]` plus noise.
    #[serde(rename = "rings")]
    TernaryRings(TernaryRings),
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct Rings {
    pub amplitude: f64,
    #[serde(default)]
    pub seed: u64,
    pub rings: Vec<Ring>,
}

/// One region of `initial.rings`: from the previous region's `r_max` (or the centre) out to its
/// own (length units, from the box's centre; absent on the last region, which reaches the edge).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Ring {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_max: Option<f64>,
    pub c0: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct TernaryRings {
    pub amplitude: f64,
    #[serde(default)]
    pub seed: u64,
    pub rings: Vec<TernaryRing>,
}

/// One region of a ternary `initial.rings`, as [`Ring`] with `phi = [φ_P, φ_N]` for `c0`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TernaryRing {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_max: Option<f64>,
    #[serde(deserialize_with = "pair")]
    pub phi: [f64; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
}

/// The index of the region at radius `r` of regions with outer radii `tops` (the last `None`).
pub(crate) fn ring_index(tops: impl Iterator<Item = Option<f64>>, r: f64) -> usize {
    let mut last = 0;
    for (k, top) in tops.enumerate() {
        last = k;
        if top.is_none_or(|t| r < t) {
            return k;
        }
    }
    last
}

impl Rings {
    pub(crate) fn index_at(&self, r: f64) -> usize {
        ring_index(self.rings.iter().map(|g| g.r_max), r)
    }
}

impl TernaryRings {
    pub(crate) fn index_at(&self, r: f64) -> usize {
        ring_index(self.rings.iter().map(|g| g.r_max), r)
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct TernaryUniformNoise {
    /// [φ_P, φ_N], strictly inside the simplex.
    #[serde(deserialize_with = "pair")]
    pub phi: [f64; 2],
    pub amplitude: f64,
    #[serde(default)]
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct TernaryLayers {
    pub amplitude: f64,
    #[serde(default)]
    pub seed: u64,
    pub layers: Vec<TernaryLayer>,
}

/// One band of a ternary `initial.layers`, as [`Layer`] with `phi = [φ_P, φ_N]` for `c0`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TernaryLayer {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_max: Option<f64>,
    /// The top in a 3D scene, whose bands run along z.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z_max: Option<f64>,
    #[serde(deserialize_with = "pair")]
    pub phi: [f64; 2],
    /// This band's noise amplitude instead of `initial.amplitude` (a film may take more noise
    /// than a bath whose solvent fraction is small).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
}

/// A composition [φ_P, φ_N]: two numbers, with a message that says so.
fn pair<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<[f64; 2], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 2]>::try_from(v.as_slice()).map_err(|_| {
        serde::de::Error::custom(format!(
            "expected [φ_P, φ_N], two fractions (φ_S = 1 − φ_P − φ_N), not {} numbers",
            v.len()
        ))
    })
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct UniformNoise {
    pub c0: f64,
    pub amplitude: f64,
    #[serde(default)]
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct Layers {
    pub amplitude: f64,
    #[serde(default)]
    pub seed: u64,
    pub layers: Vec<Layer>,
}

/// One band of `initial.layers`: from the previous band's `y_max` (or 0) up to its own `y_max`
/// (length units; absent on the last band, which reaches the top). Bands run along the last
/// axis, so a 3D scene gives `z_max` instead.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Layer {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y_max: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z_max: Option<f64>,
    pub c0: f64,
    /// This band's noise amplitude instead of `initial.amplitude`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
}

/// The key of a band's top in a scene of `dim` dimensions: bands run along the last axis.
fn top_key(dim: usize) -> &'static str {
    if dim == 3 {
        "z_max"
    } else {
        "y_max"
    }
}

/// The tops of the bands, each given under the key of the scene's last axis (and only that).
fn band_tops(bands: &[(Option<f64>, Option<f64>)], dim: usize) -> Result<Vec<Option<f64>>> {
    let (key, axis, dims) = if dim == 3 {
        ("z_max", "z", "3D")
    } else {
        ("y_max", "y", "2D")
    };
    bands
        .iter()
        .enumerate()
        .map(|(k, &(y, z))| {
            let (given, other, wrong) = if dim == 3 { (z, y, "y_max") } else { (y, z, "z_max") };
            if other.is_some() {
                return Err(bad_input!(
                    "key `initial.layers[{k}].{wrong}`: bands run along the last axis, {axis} in a {dims} scene; give `{key}`"
                ));
            }
            Ok(given)
        })
        .collect()
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct InitialFile {
    /// Relative to the scene file when given in it, to the working directory when given with
    /// `--set`; recorded as an absolute path.
    pub path: PathBuf,
}

const TAGS: [&str; 4] = ["uniform_noise", "layers", "file", "rings"];

impl InitialConfig {
    /// `ternary`: the model has two fields, so compositions are `phi = [φ_P, φ_N]`.
    pub(crate) fn from_table(
        table: Table,
        src: &Source,
        notes: &mut Vec<String>,
        ternary: bool,
    ) -> Result<InitialConfig> {
        let variants = if ternary {
            [
                Variant::new(TAGS[0], fields_of::<TernaryUniformNoise>()),
                Variant::new(TAGS[1], fields_of::<TernaryLayers>()),
                Variant::new(TAGS[2], fields_of::<InitialFile>()),
                Variant::new(TAGS[3], fields_of::<TernaryRings>()),
            ]
        } else {
            [
                Variant::new(TAGS[0], fields_of::<UniformNoise>()),
                Variant::new(TAGS[1], fields_of::<Layers>()),
                Variant::new(TAGS[2], fields_of::<InitialFile>()),
                Variant::new(TAGS[3], fields_of::<Rings>()),
            ]
        };
        let layout = Layout {
            section: "initial",
            tag: Some("kind"),
            common: &[],
            variants: &variants,
        };
        let sorted = sort(table, &layout, src, notes)?;
        let tag = TAGS[sorted.variant];
        let context = format!(" for initial.kind = \"{tag}\"");
        let t = sorted.table;
        Ok(match (sorted.variant, ternary) {
            (0, false) => InitialConfig::UniformNoise(de(t, "initial", &context, src)?),
            (1, false) => InitialConfig::Layers(de(t, "initial", &context, src)?),
            (0, true) => InitialConfig::TernaryUniformNoise(de(t, "initial", &context, src)?),
            (1, true) => InitialConfig::TernaryLayers(de(t, "initial", &context, src)?),
            (3, false) => InitialConfig::Rings(de(t, "initial", &context, src)?),
            (3, true) => InitialConfig::TernaryRings(de(t, "initial", &context, src)?),
            _ => InitialConfig::File(de(t, "initial", &context, src)?),
        })
    }

    /// The nominal compositions [φ_P, φ_N] of a ternary start (one, or one per band); `None`
    /// for a binary start or a file.
    pub fn ternary_compositions(&self) -> Option<Vec<[f64; 2]>> {
        match self {
            InitialConfig::TernaryUniformNoise(u) => Some(vec![u.phi]),
            InitialConfig::TernaryLayers(l) => Some(l.layers.iter().map(|b| b.phi).collect()),
            InitialConfig::TernaryRings(g) => Some(g.rings.iter().map(|b| b.phi).collect()),
            _ => None,
        }
    }

    /// `unit_interval`: the free energy needs c inside (0, 1). `height`: the box's extent along
    /// its last axis (y in 2D, z in 3D), of `dim` dimensions, along which layers run.
    pub(crate) fn validate(&self, unit_interval: bool, dim: usize, height: f64) -> Result<()> {
        match self {
            InitialConfig::Rings(g) => {
                let amp = non_negative(g.amplitude, "initial.amplitude")?;
                let tops: Vec<Option<f64>> = g.rings.iter().map(|r| r.r_max).collect();
                check_rings(&tops, |k| {
                    let key = format!("initial.rings[{k}]");
                    let c0 = finite(g.rings[k].c0, &format!("{key}.c0"))?;
                    let amp = ring_amplitude(g.rings[k].amplitude, amp, k)?;
                    if unit_interval && !(c0 - amp > 0.0 && c0 + amp < 1.0) {
                        return Err(bad_input!(
                            "key `{key}.c0` = {c0}: c0 ± its amplitude {amp} must lie in (0, 1) for a logarithmic free energy"
                        ));
                    }
                    Ok(())
                })
            }
            InitialConfig::TernaryRings(g) => {
                let amp = non_negative(g.amplitude, "initial.amplitude")?;
                let tops: Vec<Option<f64>> = g.rings.iter().map(|r| r.r_max).collect();
                check_rings(&tops, |k| {
                    let amp = ring_amplitude(g.rings[k].amplitude, amp, k)?;
                    inside_simplex(g.rings[k].phi, amp, &format!("initial.rings[{k}].phi"))
                })
            }
            InitialConfig::UniformNoise(u) => {
                let c0 = finite(u.c0, "initial.c0")?;
                let amp = non_negative(u.amplitude, "initial.amplitude")?;
                if unit_interval && !(c0 > 0.0 && c0 < 1.0) {
                    return Err(bad_input!(
                        "key `initial.c0` = {c0}: must lie in (0, 1) for a logarithmic free energy"
                    ));
                }
                if unit_interval && !(c0 - amp > 0.0 && c0 + amp < 1.0) {
                    return Err(bad_input!(
                        "key `initial.amplitude` = {amp}: c0 ± amplitude = [{}, {}] leaves (0, 1), where the logarithmic free energy is defined",
                        c0 - amp,
                        c0 + amp
                    ));
                }
                Ok(())
            }
            InitialConfig::Layers(l) => l.validate(unit_interval, dim, height),
            InitialConfig::File(_) => Ok(()),
            InitialConfig::TernaryUniformNoise(u) => {
                let amp = non_negative(u.amplitude, "initial.amplitude")?;
                inside_simplex(u.phi, amp, "initial.phi")
            }
            InitialConfig::TernaryLayers(l) => {
                let amp = non_negative(l.amplitude, "initial.amplitude")?;
                if l.layers.is_empty() {
                    return Err(bad_input!(
                        "key `initial.layers` is empty: give bands from the bottom up, e.g. [{{ y_max = 150.0, phi = [0.2, 1e-3] }}, {{ phi = [1e-3, 0.98] }}]"
                    ));
                }
                let given: Vec<_> = l.layers.iter().map(|b| (b.y_max, b.z_max)).collect();
                check_bands(&band_tops(&given, dim)?, top_key(dim), height, |k| {
                    let amp = band_amplitude(l.layers[k].amplitude, amp, k)?;
                    inside_simplex(l.layers[k].phi, amp, &format!("initial.layers[{k}].phi"))
                })
            }
        }
    }
}

/// Region k's noise amplitude: its own, checked, or the scene's `initial.amplitude`.
fn ring_amplitude(own: Option<f64>, scene: f64, k: usize) -> Result<f64> {
    match own {
        Some(a) => non_negative(a, &format!("initial.rings[{k}].amplitude")),
        None => Ok(scene),
    }
}

/// Regions from the centre out in increasing `r_max`, absent on the last one; `each(k)` checks
/// region k's composition first.
fn check_rings(tops: &[Option<f64>], each: impl Fn(usize) -> Result<()>) -> Result<()> {
    if tops.is_empty() {
        return Err(bad_input!(
            "key `initial.rings` is empty: give regions from the centre out, e.g. [{{ r_max = 20.0, c0 = 0.1 }}, {{ c0 = 0.4 }}]"
        ));
    }
    let last = tops.len() - 1;
    let mut inside = 0.0;
    for (k, t) in tops.iter().enumerate() {
        let key = format!("initial.rings[{k}].r_max");
        each(k)?;
        match (*t, k == last) {
            (Some(r), false) => {
                let r = finite(r, &key)?;
                if r <= inside {
                    return Err(bad_input!(
                        "key `{key}` = {r}: must exceed the region inside it ({inside})"
                    ));
                }
                inside = r;
            }
            (None, true) => {}
            (Some(r), true) => {
                return Err(bad_input!(
                    "key `{key}` = {r}: the last region reaches the edge; leave its r_max out"
                ))
            }
            (None, false) => {
                return Err(bad_input!(
                    "key `{key}` is missing: every region but the last needs one"
                ))
            }
        }
    }
    Ok(())
}

/// Band k's noise amplitude: its own, checked, or the scene's `initial.amplitude`.
fn band_amplitude(own: Option<f64>, scene: f64, k: usize) -> Result<f64> {
    match own {
        Some(a) => non_negative(a, &format!("initial.layers[{k}].amplitude")),
        None => Ok(scene),
    }
}

/// A ternary composition [φ_P, φ_N] strictly inside the simplex, with room for the noise:
/// φ_P − a > 0, φ_N − a > 0, φ_S − 2a > 0 for amplitude a.
fn inside_simplex(phi: [f64; 2], amp: f64, key: &str) -> Result<()> {
    for (i, v) in phi.iter().enumerate() {
        finite(*v, &format!("{key}[{i}]"))?;
    }
    let s = 1.0 - phi[0] - phi[1];
    // φ_S to 12 digits (0.1, not 0.09999999999999998).
    let shown = (s * 1e12).round() / 1e12;
    if !(phi[0] - amp > 0.0 && phi[1] - amp > 0.0 && s - 2.0 * amp > 0.0) {
        let room = if amp > 0.0 {
            format!(", with room for initial.amplitude = {amp} (φ_P − a > 0, φ_N − a > 0, φ_S − 2a > 0)")
        } else {
            String::new()
        };
        return Err(bad_input!(
            "key `{key}` = [{}, {}] (φ_S = 1 − φ_P − φ_N = {shown}): a composition [φ_P, φ_N] must lie strictly inside the simplex, φ_P > 0, φ_N > 0, φ_P + φ_N < 1{room}, where the logarithmic free energy is defined",
            phi[0],
            phi[1]
        ));
    }
    Ok(())
}

/// Bands that tile the height in increasing tops (`top` = "y_max" or "z_max", absent on the last
/// one); `each(k)` checks band k's composition first.
fn check_bands(
    tops: &[Option<f64>],
    top: &str,
    height: f64,
    each: impl Fn(usize) -> Result<()>,
) -> Result<()> {
    let last = tops.len() - 1;
    let mut below = 0.0;
    for (k, t) in tops.iter().enumerate() {
        let key = format!("initial.layers[{k}]");
        each(k)?;
        match (*t, k == last) {
            (Some(y), false) => {
                let y = finite(y, &format!("{key}.{top}"))?;
                if !(y > below && y < height) {
                    return Err(bad_input!(
                        "key `{key}.{top}` = {y}: must exceed the band below ({below}) and lie below the top of the box ({height})"
                    ));
                }
                below = y;
            }
            (None, true) => {}
            (Some(y), true) => {
                return Err(bad_input!(
                    "key `{key}.{top}` = {y}: the last band reaches the top of the box; leave its {top} out"
                ))
            }
            (None, false) => {
                return Err(bad_input!(
                    "key `{key}.{top}` is missing: every band but the last needs one"
                ))
            }
        }
    }
    Ok(())
}

impl Layers {
    /// Bands that tile the height in increasing `y_max`, each c0 ± amplitude inside (0, 1) under
    /// a logarithmic free energy.
    fn validate(&self, unit_interval: bool, dim: usize, height: f64) -> Result<()> {
        let amp = non_negative(self.amplitude, "initial.amplitude")?;
        if self.layers.is_empty() {
            return Err(bad_input!(
                "key `initial.layers` is empty: give bands from the bottom up, e.g. [{{ y_max = 150.0, c0 = 0.4 }}, {{ c0 = 0.01 }}]"
            ));
        }
        let given: Vec<_> = self.layers.iter().map(|l| (l.y_max, l.z_max)).collect();
        check_bands(&band_tops(&given, dim)?, top_key(dim), height, |k| {
            let key = format!("initial.layers[{k}]");
            let c0 = finite(self.layers[k].c0, &format!("{key}.c0"))?;
            let amp = band_amplitude(self.layers[k].amplitude, amp, k)?;
            if unit_interval && !(c0 - amp > 0.0 && c0 + amp < 1.0) {
                return Err(bad_input!(
                    "key `{key}.c0` = {c0}: c0 ± its amplitude {amp} = [{}, {}] must lie in (0, 1) for a logarithmic free energy",
                    c0 - amp,
                    c0 + amp
                ));
            }
            Ok(())
        })
    }

    /// The band at height `y` (along the last axis).
    pub(crate) fn band_at(&self, y: f64) -> &Layer {
        self.layers
            .iter()
            .find(|l| l.y_max.or(l.z_max).is_none_or(|top| y < top))
            .unwrap_or(&self.layers[self.layers.len() - 1])
    }
}

impl TernaryLayers {
    /// The noise amplitude of band k.
    pub(crate) fn amplitude_of(&self, k: usize) -> f64 {
        self.layers[k].amplitude.unwrap_or(self.amplitude)
    }

    /// The index of the band at height `y` (along the last axis).
    pub(crate) fn band_index(&self, y: f64) -> usize {
        self.layers
            .iter()
            .position(|l| l.y_max.or(l.z_max).is_none_or(|top| y < top))
            .unwrap_or(self.layers.len() - 1)
    }
}
