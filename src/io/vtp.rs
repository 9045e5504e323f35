//! VTK XML PolyData (.vtp) surfaces: a triangle mesh (Float64 points, one polygon cell per
//! triangle), written with vtkio atomically. `sphch figures` writes a 3D run's isosurfaces this
//! way, so ParaView draws the interface as a surface without a Contour filter of its own.
//! Particles that are not a lattice are PolyData too, of vertex cells: [`particles`].

pub mod particles;

pub use particles::{read_particles_vtp, write_particles_vtp, Particles, VectorData};

use std::path::Path;

use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataSet, IOBuffer, PolyDataPiece, Version, VertexNumbers, Vtk,
};

use super::{invalid, write_atomic, OutputError};

/// Write `triangles` (indices into `vertices`) as one VTK XML PolyData file at `path`: base64
/// inline, little endian; `normals` (one per vertex, or none) as the point array `Normals`, marked
/// as the normals ParaView shades with. Refused before anything is written: an index out of
/// range, a count of normals other than the vertices', or a coordinate that is not finite
/// (ParaView would draw garbage).
pub fn write_vtp(
    path: &Path,
    vertices: &[[f64; 3]],
    normals: &[[f64; 3]],
    triangles: &[[usize; 3]],
) -> Result<(), OutputError> {
    if !normals.is_empty() && normals.len() != vertices.len() {
        return Err(invalid(
            path,
            format!("{} normals for {} vertices", normals.len(), vertices.len()),
        ));
    }
    if let Some(t) = triangles
        .iter()
        .find(|t| t.iter().any(|&k| k >= vertices.len()))
    {
        return Err(invalid(
            path,
            format!(
                "triangle {t:?} indexes past the {} vertices",
                vertices.len()
            ),
        ));
    }
    if let Some(p) = vertices
        .iter()
        .chain(normals)
        .find(|p| !p.iter().all(|x| x.is_finite()))
    {
        return Err(invalid(
            path,
            format!("vertex or normal {p:?} is not finite"),
        ));
    }
    let points: Vec<f64> = vertices.iter().flatten().copied().collect();
    let connectivity: Vec<u64> = triangles.iter().flatten().map(|&k| k as u64).collect();
    let offsets: Vec<u64> = (1..=triangles.len() as u64).map(|k| 3 * k).collect();
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        byte_order: ByteOrder::LittleEndian,
        title: String::new(),
        file_path: None,
        data: DataSet::inline(PolyDataPiece {
            points: IOBuffer::F64(points),
            verts: None,
            lines: None,
            polys: Some(VertexNumbers::XML {
                connectivity,
                offsets,
            }),
            strips: None,
            data: Attributes {
                point: if normals.is_empty() {
                    Vec::new()
                } else {
                    vec![Attribute::normals("Normals")
                        .with_data(normals.iter().flatten().copied().collect::<Vec<f64>>())]
                },
                cell: Vec::new(),
            },
        }),
    };
    let mut bytes = Vec::with_capacity(128 + vertices.len() * 32 + triangles.len() * 40);
    bytes.extend_from_slice(b"<?xml version=\"1.0\"?>\n");
    vtk.write_xml(&mut bytes)
        .map_err(|e| OutputError::Vtk(format!("writing {}: {e}", path.display())))?;
    bytes.push(b'\n');
    if vertices.is_empty() {
        // vtkio leaves out counts that are zero; VTK's reader needs NumberOfPoints on every piece
        // (a snapshot without an interface is an empty surface, not an unreadable file).
        bytes = with_empty_counts(bytes);
    }
    write_atomic(path, &bytes)
}

/// `<Piece>` with its zero counts spelled out.
fn with_empty_counts(bytes: Vec<u8>) -> Vec<u8> {
    let text = String::from_utf8_lossy(&bytes).replacen(
        "<Piece>",
        "<Piece NumberOfPoints=\"0\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
        1,
    );
    text.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use vtkio::model::Piece;

    /// The points and triangles of a .vtp, read back with vtkio.
    fn read(path: &Path) -> (Vec<f64>, Vec<u64>, Vec<u64>) {
        let vtk = Vtk::import(path).unwrap();
        let DataSet::PolyData { pieces, .. } = vtk.data else {
            panic!("not PolyData")
        };
        let Piece::Inline(p) = pieces.into_iter().next().unwrap() else {
            panic!("not inline")
        };
        let points = p.points.cast_into::<f64>().unwrap();
        match p.polys {
            Some(VertexNumbers::XML {
                connectivity,
                offsets,
            }) => (points, connectivity, offsets),
            None => (points, vec![], vec![]),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_tetrahedron_round_trips_and_bad_meshes_write_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.vtp");
        let v = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0 / 3.0],
        ];
        let t = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let g = [[0.0, 0.0, -1.0]; 4];
        write_vtp(&path, &v, &g, &t).unwrap();
        assert!(!dir.path().join("s.vtp.tmp").exists());
        let (points, conn, offsets) = read(&path);
        assert_eq!(points, v.iter().flatten().copied().collect::<Vec<_>>());
        assert_eq!(conn, [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]);
        assert_eq!(offsets, [3, 6, 9, 12]);

        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("Normals=\"Normals\""), "{text}");
        let vtk = Vtk::import(&path).unwrap();
        let DataSet::PolyData { pieces, .. } = vtk.data else {
            panic!()
        };
        let Piece::Inline(p) = &pieces[0] else {
            panic!()
        };
        let vtkio::model::Attribute::DataArray(a) = &p.data.point[0] else {
            panic!()
        };
        assert_eq!(a.name, "Normals");
        assert_eq!(a.data.clone().cast_into::<f64>().unwrap(), g.concat());

        for (v, g, t, what) in [
            (&v[..], &[][..], &[[0, 1, 4]][..], "indexes past"),
            (&[[0.0, f64::NAN, 0.0]][..], &[][..], &[][..], "not finite"),
            (&v[..], &g[..2], &t[..], "2 normals for 4 vertices"),
        ] {
            let bad = dir.path().join("bad.vtp");
            let e = write_vtp(&bad, v, g, t).unwrap_err().to_string();
            assert!(e.contains(what) && e.contains("bad.vtp"), "{e}");
            assert!(!bad.exists());
        }
        // An empty surface is a readable file with zero points.
        let empty = dir.path().join("empty.vtp");
        write_vtp(&empty, &[], &[], &[]).unwrap();
        let text = std::fs::read_to_string(&empty).unwrap();
        assert!(text.contains("NumberOfPoints=\"0\""), "{text}");
        assert!(read(&empty).0.is_empty());
    }
}
