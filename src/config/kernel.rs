//! `[kernel]`: the SPH kernel and its width, given one way or the other.

use crate::bad_input;
use crate::error::{Error, Result};
use crate::validate::positive;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    Quintic,
}

/// The kernel's width in units of spacing: the paper's "h = 3.1 L0" read as the support radius
/// (the default scenes) or literally as Morris's smoothing length, whose support is 3h.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KernelWidth {
    SupportRadius(f64),
    SmoothingLength(f64),
}

/// `kernel.laplacian`: the SPH Laplacian of both levels of the biharmonic.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LaplacianKind {
    /// Brookshaw's (the paper's Eq. 11): exact on a lattice, inconsistent on disordered particles.
    #[default]
    Brookshaw,
    /// The conservative part of a renormalised Laplacian ([`crate::operators`]): for disordered
    /// particles.
    Corrected,
}

impl LaplacianKind {
    fn is_brookshaw(&self) -> bool {
        *self == LaplacianKind::Brookshaw
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(try_from = "KernelKeys", into = "KernelKeys")]
pub struct KernelConfig {
    pub kind: KernelKind,
    pub width: KernelWidth,
    pub laplacian: LaplacianKind,
}

/// The keys as they stand in the file: exactly one of the two widths.
#[derive(Deserialize, Serialize)]
struct KernelKeys {
    kind: KernelKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    support_radius: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    smoothing_length: Option<f64>,
    #[serde(default, skip_serializing_if = "LaplacianKind::is_brookshaw")]
    laplacian: LaplacianKind,
}

impl TryFrom<KernelKeys> for KernelConfig {
    type Error = Error;
    fn try_from(k: KernelKeys) -> Result<KernelConfig> {
        let width = match (k.support_radius, k.smoothing_length) {
            (Some(r), None) => KernelWidth::SupportRadius(r),
            (None, Some(h)) => KernelWidth::SmoothingLength(h),
            (Some(_), Some(_)) => {
                return Err(bad_input!(
                    "keys `kernel.support_radius` and `kernel.smoothing_length` both given; give exactly one"
                ))
            }
            (None, None) => {
                return Err(bad_input!(
                    "give one of `kernel.support_radius` or `kernel.smoothing_length` (in units of spacing)"
                ))
            }
        };
        Ok(KernelConfig {
            kind: k.kind,
            width,
            laplacian: k.laplacian,
        })
    }
}

impl From<KernelConfig> for KernelKeys {
    fn from(k: KernelConfig) -> KernelKeys {
        let (support_radius, smoothing_length) = match k.width {
            KernelWidth::SupportRadius(r) => (Some(r), None),
            KernelWidth::SmoothingLength(h) => (None, Some(h)),
        };
        KernelKeys {
            kind: k.kind,
            support_radius,
            smoothing_length,
            laplacian: k.laplacian,
        }
    }
}

impl KernelConfig {
    /// Support radius in units of spacing.
    pub(crate) fn support_in_spacings(&self) -> f64 {
        match self.width {
            KernelWidth::SupportRadius(r) => r,
            KernelWidth::SmoothingLength(h) => 3.0 * h,
        }
    }

    /// Neighbours a particle has in the interior of a lattice of `dim` (2 or 3) dimensions:
    /// the lattice sites inside the support's disc or sphere, about its area or volume.
    pub(crate) fn neighbours_estimate(&self, dim: usize) -> f64 {
        let r = self.support_in_spacings();
        if dim == 3 {
            4.0 / 3.0 * std::f64::consts::PI * r * r * r
        } else {
            std::f64::consts::PI * r * r
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        match self.width {
            KernelWidth::SupportRadius(r) => {
                if positive(r, "kernel.support_radius")? <= 1.0 {
                    return Err(bad_input!("key `kernel.support_radius` = {r}: must exceed 1 (spacing units) so a particle has neighbours"));
                }
            }
            KernelWidth::SmoothingLength(h) => {
                if positive(h, "kernel.smoothing_length")? * 3.0 <= 1.0 {
                    return Err(bad_input!("key `kernel.smoothing_length` = {h}: the support 3h must exceed 1 (spacing units)"));
                }
            }
        }
        Ok(())
    }
}
