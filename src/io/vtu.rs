//! VTK XML UnstructuredGrid snapshots (.vtu): one vertex cell per particle, Float64 point data.
//! Runs before the `.vti` snapshots wrote these; they are still read (by [`read_vtu`], and placed on
//! the lattice by position in [`super::rundir`]). ParaView draws them, but its Contour, Slice and
//! Clip filters find no cells to work on, which is why new runs write [`super::vti`] files.
//! Written with vtkio (base64 inline, little endian, UInt64 headers) atomically; read back with
//! vtkio's reader.

use std::path::Path;

use vtkio::model::{
    ByteOrder, CellType, Cells, DataSet, IOBuffer, Piece, UnstructuredGridPiece, Version,
    VertexNumbers, Vtk,
};

use super::vtk::PointData;
use super::vtk::{check_point_data, encode, parse, point_arrays, point_attributes, read_bytes};
use super::{malformed, write_atomic, OutputError};

/// Write one VTK XML UnstructuredGrid (.vtu) file: `points` as Float64
/// coordinates, one `VTK_VERTEX` cell per point, and one Float64 scalar
/// point-data array per `(name, values)` entry (each must have
/// `points.len()` values). Base64 "binary" inline encoding, little endian,
/// UInt64 headers, no compression. Written atomically.
pub fn write_vtu(
    path: &Path,
    points: &[[f64; 3]],
    point_data: &[(&str, &[f64])],
) -> Result<(), OutputError> {
    let n = points.len();
    check_point_data(path, n, point_data)?;
    let coords: Vec<f64> = points.iter().flat_map(|p| p.iter().copied()).collect();
    let connectivity: Vec<u64> = (0..n as u64).collect();
    let offsets: Vec<u64> = (1..=n as u64).collect();
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        byte_order: ByteOrder::LittleEndian,
        title: String::new(),
        file_path: None,
        data: DataSet::inline(UnstructuredGridPiece {
            points: IOBuffer::F64(coords),
            cells: Cells {
                cell_verts: VertexNumbers::XML {
                    connectivity,
                    offsets,
                },
                types: vec![CellType::Vertex; n],
            },
            data: point_attributes(point_data),
        }),
    };
    let mut bytes = encode(path, vtk, 64 + n * (3 + point_data.len()) * 12)?;
    if n == 0 {
        // vtkio omits zero-valued NumberOfPoints/NumberOfCells, which VTK's
        // reader rejects ("Piece 0 is missing its NumberOfPoints attribute").
        bytes = patch_empty_piece(bytes);
    }
    write_atomic(path, &bytes)
}

fn patch_empty_piece(bytes: Vec<u8>) -> Vec<u8> {
    let needle = b"<Piece>";
    match bytes.windows(needle.len()).position(|w| w == needle) {
        Some(pos) => {
            let mut out = Vec::with_capacity(bytes.len() + 40);
            out.extend_from_slice(&bytes[..pos]);
            out.extend_from_slice(b"<Piece NumberOfPoints=\"0\" NumberOfCells=\"0\">");
            out.extend_from_slice(&bytes[pos + needle.len()..]);
            out
        }
        None => bytes,
    }
}

/// Read back a .vtu (as written by [`write_vtu`]) with vtkio's reader.
/// Returns the points and every point-data array (converted to f64, in file
/// order; multi-component arrays are returned flattened). Cells are ignored.
/// The file extension is not checked. Every failure, a missing file included, is
/// [`OutputError::Malformed`] naming the file.
pub fn read_vtu(path: &Path) -> Result<(Vec<[f64; 3]>, PointData), OutputError> {
    let vtk_err = |msg: String| malformed(path, None, msg);
    let vtk = parse(path, &read_bytes(path)?)?;
    let pieces = match vtk.data {
        DataSet::UnstructuredGrid { pieces, .. } => pieces,
        _ => return Err(vtk_err("not an UnstructuredGrid file".into())),
    };

    let mut points: Vec<[f64; 3]> = Vec::new();
    let mut arrays: PointData = Vec::new();
    for (k, piece) in pieces.into_iter().enumerate() {
        let piece = match piece {
            Piece::Inline(p) => *p,
            _ => return Err(vtk_err("only inline pieces are supported".into())),
        };
        let coords: Vec<f64> = piece
            .points
            .cast_into::<f64>()
            .ok_or_else(|| vtk_err("points are not numeric".into()))?;
        if !coords.len().is_multiple_of(3) {
            return Err(vtk_err(format!(
                "{} point coordinates is not a multiple of 3",
                coords.len()
            )));
        }
        points.extend(coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));

        let piece_arrays = point_arrays(path, piece.data.point)?;
        if k == 0 {
            arrays = piece_arrays;
            continue;
        }
        // Further pieces must carry the same arrays in the same order.
        let same = piece_arrays.len() == arrays.len()
            && piece_arrays.iter().zip(&arrays).all(|(a, b)| a.0 == b.0);
        if !same {
            return Err(vtk_err(format!(
                "piece {k} has a different set of point arrays"
            )));
        }
        for ((_, v), (_, values)) in arrays.iter_mut().zip(piece_arrays) {
            v.extend(values);
        }
    }
    Ok((points, arrays))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;
    use vtkio::model::Attribute;

    fn sample_points() -> Vec<[f64; 3]> {
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.5, 0.0],
            [0.1, 0.2, 0.3],
            [-1.25e-7, 3.0e9, std::f64::consts::PI],
            [f64::MIN_POSITIVE, -0.0, 1.0 / 3.0],
            [2.0, 2.0, 2.0],
            [0.7, -0.3, 1e300],
        ]
    }

    #[test]
    fn vtu_roundtrip_with_vtkio_reader() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snap_000000.vtu");
        let pts = sample_points();
        let c: Vec<f64> = (0..7).map(|i| (i as f64 * 0.37).sin()).collect();
        let mu: Vec<f64> = (0..7).map(|i| 1.0 / (i as f64 + 3.0) - 1e-12).collect();
        write_vtu(&path, &pts, &[("c", &c), ("mu", &mu)]).unwrap();
        assert!(!dir.path().join("snap_000000.vtu.tmp").exists());

        // vtkio's own reader, by extension.
        let vtk = Vtk::import(&path).unwrap();
        let piece = match vtk.data {
            DataSet::UnstructuredGrid { pieces, .. } => {
                assert_eq!(pieces.len(), 1);
                match pieces.into_iter().next().unwrap() {
                    Piece::Inline(p) => *p,
                    other => panic!("unexpected piece {other:?}"),
                }
            }
            other => panic!("unexpected data set {other:?}"),
        };
        // Points stored as Float64, exact.
        let coords = match &piece.points {
            IOBuffer::F64(v) => v.clone(),
            other => panic!("points not F64: {other:?}"),
        };
        let expect: Vec<f64> = pts.iter().flat_map(|p| p.iter().copied()).collect();
        assert_eq!(coords.len(), 21);
        for (a, b) in coords.iter().zip(&expect) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        // Cells: 7 vertices, cell i = [i].
        assert_eq!(piece.cells.num_cells(), 7);
        assert!(piece.cells.types.iter().all(|t| *t == CellType::Vertex));
        let (conn, offs) = piece.cells.cell_verts.clone().into_xml();
        assert_eq!(conn, (0..7).collect::<Vec<u64>>());
        assert_eq!(offs, (1..=7).collect::<Vec<u64>>());
        // Point data: two F64 arrays, named, in order, exact.
        assert_eq!(piece.data.point.len(), 2);
        for (attr, (name, vals)) in piece.data.point.iter().zip([("c", &c), ("mu", &mu)]) {
            match attr {
                Attribute::DataArray(da) => {
                    assert_eq!(da.name, name);
                    match &da.data {
                        IOBuffer::F64(v) => assert_eq!(v, vals),
                        other => panic!("array {name} not F64: {other:?}"),
                    }
                }
                other => panic!("unexpected attribute {other:?}"),
            }
        }

        // Our reader.
        let (p2, arrays) = read_vtu(&path).unwrap();
        assert_eq!(p2.len(), 7);
        for (a, b) in p2.iter().zip(&pts) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
        assert_eq!(arrays.len(), 2);
        assert_eq!(arrays[0].0, "c");
        assert_eq!(arrays[0].1, c);
        assert_eq!(arrays[1].0, "mu");
        assert_eq!(arrays[1].1, mu);
    }

    #[test]
    fn vtu_rejects_bad_lengths_and_overwrites_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.vtu");
        let pts = sample_points();
        let short = [1.0; 6];
        assert!(matches!(
            write_vtu(&path, &pts, &[("c", &short)]),
            Err(OutputError::Invalid { .. })
        ));
        assert!(!path.exists());
        let c = [2.0; 7];
        assert!(write_vtu(&path, &pts, &[("c", &c), ("c", &c)]).is_err());
        // Overwrite existing file with different content.
        write_vtu(&path, &pts, &[("c", &c)]).unwrap();
        write_vtu(&path, &pts[..3], &[("phi", &c[..3])]).unwrap();
        let (p, a) = read_vtu(&path).unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(a, vec![("phi".to_string(), vec![2.0; 3])]);
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.vtu")]);
    }

    #[test]
    fn vtu_special_values_and_names() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.vtu");
        let pts = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]];
        let v = [f64::NAN, f64::INFINITY];
        write_vtu(&path, &pts, &[("a<b&\"c\"", &v)]).unwrap();
        let (_, a) = read_vtu(&path).unwrap();
        assert_eq!(a[0].0, "a<b&\"c\"");
        assert!(a[0].1[0].is_nan());
        assert_eq!(a[0].1[1], f64::INFINITY);
    }

    #[test]
    fn vtu_no_points() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.vtu");
        write_vtu(&path, &[], &[("c", &[])]).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("<Piece NumberOfPoints=\"0\" NumberOfCells=\"0\">"),
            "{text}"
        );
        let (p, a) = read_vtu(&path).unwrap();
        assert!(p.is_empty());
        assert_eq!(a.len(), 1);
        assert!(a[0].1.is_empty());
    }
}
