//! What the two VTK XML snapshot formats ([`super::vti`], [`super::vtu`]) share: the checks of
//! the point-data arrays a writer is given, their conversion to vtkio attributes, the encoding of
//! a model to bytes, the parse of a file's bytes, and the collection of the point arrays read back.

use std::path::Path;

use vtkio::model::{Attribute, Attributes, Vtk};

use super::{invalid, malformed, OutputError};

/// Named point-data arrays, in file order.
pub type PointData = Vec<(String, Vec<f64>)>;

/// Refuse point data a reader could not take back unambiguously: an array whose length is not
/// `n` (one value a point), an empty name, or a name used twice (readers look fields up by name).
pub(super) fn check_point_data(
    path: &Path,
    n: usize,
    point_data: &[(&str, &[f64])],
) -> Result<(), OutputError> {
    for (i, (name, values)) in point_data.iter().enumerate() {
        if values.len() != n {
            return Err(invalid(
                path,
                format!(
                    "point data array '{name}' has {} values, expected {n} (one per point)",
                    values.len()
                ),
            ));
        }
        if name.is_empty() {
            return Err(invalid(path, "point data array with empty name"));
        }
        if point_data[..i].iter().any(|(other, _)| other == name) {
            return Err(invalid(
                path,
                format!("duplicate point data array '{name}'"),
            ));
        }
    }
    Ok(())
}

/// One Float64 scalar point array per entry, no cell data.
pub(super) fn point_attributes(point_data: &[(&str, &[f64])]) -> Attributes {
    Attributes {
        point: point_data
            .iter()
            .map(|(name, values)| Attribute::scalars(*name, 1).with_data(values.to_vec()))
            .collect(),
        cell: Vec::new(),
    }
}

/// The file's bytes: an XML declaration, then vtkio's rendering of `vtk` (base64 inline arrays,
/// UInt64 headers, no compression: Float64 values compress poorly, and an uncompressed file is
/// read by every VTK version).
pub(super) fn encode(path: &Path, vtk: Vtk, capacity: usize) -> Result<Vec<u8>, OutputError> {
    let mut bytes = Vec::with_capacity(capacity);
    bytes.extend_from_slice(b"<?xml version=\"1.0\"?>\n");
    vtk.write_xml(&mut bytes)
        .map_err(|e| OutputError::Vtk(format!("writing {}: {e}", path.display())))?;
    bytes.push(b'\n');
    Ok(bytes)
}

/// Parse `bytes` (the contents of `path`) with vtkio. A failure is [`OutputError::Malformed`]
/// naming the file.
pub(super) fn parse(path: &Path, bytes: &[u8]) -> Result<Vtk, OutputError> {
    Vtk::parse_xml(bytes)
        .map_err(|e| malformed(path, None, format!("not a readable VTK XML file ({e})")))
}

/// Read a whole file as input: a missing or unreadable file is [`OutputError::Malformed`].
pub(super) fn read_bytes(path: &Path) -> Result<Vec<u8>, OutputError> {
    std::fs::read(path).map_err(|e| malformed(path, None, format!("cannot read: {e}")))
}

/// The data arrays among `attributes`, each converted to f64 (multi-component arrays flattened),
/// in file order. Attributes that are not data arrays are skipped.
pub(super) fn point_arrays(
    path: &Path,
    attributes: Vec<Attribute>,
) -> Result<PointData, OutputError> {
    attributes
        .into_iter()
        .filter_map(|attr| match attr {
            Attribute::DataArray(da) => Some(da),
            _ => None,
        })
        .map(|da| {
            let values = da.data.cast_into::<f64>().ok_or_else(|| {
                malformed(path, None, format!("array '{}' is not numeric", da.name))
            })?;
            Ok((da.name, values))
        })
        .collect()
}
