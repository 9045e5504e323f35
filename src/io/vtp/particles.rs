//! Particle snapshots as VTK XML PolyData (.vtp): one vertex cell per particle, for scenes whose
//! particles are not a lattice (an image grid would misplace them). Scalars and 3-component
//! vectors are Float64 point arrays, the particle identities a UInt64 array `id` that follows a
//! particle between snapshots; the first vector array is marked active so that ParaView's Glyph
//! filter orients by it without a choice.
//!
//! Reading: as for a `.vti`, the XML outline is scanned with quick-xml before vtkio decodes it,
//! since vtkio drops an array it cannot decode without a word. A surface mesh (lines, polygons,
//! strips) is not a particle file and is refused, as is a value that is not finite.

use std::path::Path;

use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataSet, IOBuffer, Piece, PolyDataPiece, Version,
    VertexNumbers, Vtk,
};

use super::super::vtk::{check_point_data, encode, parse, read_bytes, PointData};
use super::super::xml::{self, attribute, walk, Item};
use super::super::{invalid, malformed, write_atomic, OutputError};
use super::with_empty_counts;

/// Named 3-component point arrays, in file order.
pub type VectorData = Vec<(String, Vec<[f64; 3]>)>;

/// A particle file read back: the positions, the scalar and the vector arrays, the ids.
pub type Particles = (Vec<[f64; 3]>, PointData, VectorData, Vec<u64>);

/// The name of the identity array.
const ID: &str = "id";

/// Write the particles at `points` as one VTK XML PolyData file at `path`, atomically: `scalars`
/// and `vectors` as Float64 point arrays, `ids` as the UInt64 point array `id`. Refused before
/// anything is written: an array (ids included) whose length is not the particles', a coordinate
/// or value that is not finite, an empty name, or a name used twice (`id` included).
pub fn write_particles_vtp(
    path: &Path,
    points: &[[f64; 3]],
    scalars: &[(&str, &[f64])],
    vectors: &[(&str, &[[f64; 3]])],
    ids: &[u64],
) -> Result<(), OutputError> {
    let n = points.len();
    if n > u32::MAX as usize {
        return Err(invalid(
            path,
            format!("{n} particles: a .vtp holds at most {}", u32::MAX),
        ));
    }
    if let Some(k) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(invalid(
            path,
            format!("particle {k} at {:?} is not finite", points[k]),
        ));
    }
    if ids.len() != n {
        return Err(invalid(
            path,
            format!("{} ids for {n} particles", ids.len()),
        ));
    }
    check_point_data(path, n, scalars)?;
    for (name, values) in scalars {
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                path,
                format!("point data array '{name}' is {} at particle {k}", values[k]),
            ));
        }
    }
    let mut names: Vec<&str> = scalars.iter().map(|(name, _)| *name).collect();
    for (name, values) in vectors {
        if values.len() != n {
            return Err(invalid(
                path,
                format!(
                    "vector array '{name}' has {} values, expected {n} (one per point)",
                    values.len()
                ),
            ));
        }
        if name.is_empty() {
            return Err(invalid(path, "vector array with empty name"));
        }
        if names.contains(name) {
            return Err(invalid(
                path,
                format!("duplicate point data array '{name}'"),
            ));
        }
        names.push(name);
        if let Some(k) = values.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
            return Err(invalid(
                path,
                format!("vector array '{name}' is {:?} at particle {k}", values[k]),
            ));
        }
    }
    if names.contains(&ID) {
        return Err(invalid(
            path,
            format!("point data array '{ID}' is the particle ids' name"),
        ));
    }

    let bytes = render(path, points, scalars, vectors, ids)?;
    write_atomic(path, &bytes)
}

/// The file's bytes, unchecked.
fn render(
    path: &Path,
    points: &[[f64; 3]],
    scalars: &[(&str, &[f64])],
    vectors: &[(&str, &[[f64; 3]])],
    ids: &[u64],
) -> Result<Vec<u8>, OutputError> {
    let n = points.len();
    let mut point = Vec::with_capacity(scalars.len() + vectors.len() + 1);
    for (name, values) in scalars {
        point.push(Attribute::scalars(*name, 1).with_data(values.to_vec()));
    }
    for (name, values) in vectors {
        let flat: Vec<f64> = values.iter().flatten().copied().collect();
        point.push(Attribute::vectors(*name).with_data(flat));
    }
    point.push(Attribute::generic(ID, 1).with_data(ids.to_vec()));
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        byte_order: ByteOrder::LittleEndian,
        title: String::new(),
        file_path: None,
        data: DataSet::inline(PolyDataPiece {
            points: IOBuffer::F64(points.iter().flatten().copied().collect()),
            verts: Some(VertexNumbers::XML {
                connectivity: (0..n as u64).collect(),
                offsets: (1..=n as u64).collect(),
            }),
            lines: None,
            polys: None,
            strips: None,
            data: Attributes {
                point,
                cell: Vec::new(),
            },
        }),
    };
    let width = 3 + scalars.len() + 3 * vectors.len() + 3;
    let bytes = encode(path, vtk, 512 + n * width * 11)?;
    // vtkio leaves out zero counts, which VTK's reader needs.
    Ok(if n == 0 {
        with_empty_counts(bytes)
    } else {
        bytes
    })
}

/// Read back a particle .vtp as [`write_particles_vtp`] writes it, with vtkio's reader: the
/// positions, the scalar arrays, the vector arrays (each in file order) and the ids. Every
/// failure, a missing file included, is [`OutputError::Malformed`] naming the file and the fault.
pub fn read_particles_vtp(path: &Path) -> Result<Particles, OutputError> {
    let bad = |msg: String| malformed(path, None, msg);
    let bytes = read_bytes(path)?;
    let header = scan(&bytes).map_err(bad)?;
    let vtk = parse(path, &bytes)?;
    let DataSet::PolyData { pieces, .. } = vtk.data else {
        return Err(bad("not a PolyData file".into()));
    };
    let Some(Piece::Inline(piece)) = pieces.into_iter().next() else {
        return Err(bad("the piece is not inline".into()));
    };
    let n = header.points;
    let coords = piece
        .points
        .cast_into::<f64>()
        .ok_or_else(|| bad("the points are not numeric".into()))?;
    if coords.len() != 3 * n {
        return Err(bad(format!(
            "{} point coordinates for {n} points (truncated or corrupt data?)",
            coords.len()
        )));
    }
    let points: Vec<[f64; 3]> = coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    if let Some(k) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(bad(format!("point {k} at {:?} is not finite", points[k])));
    }
    check_vertices(n, piece.verts).map_err(bad)?;

    let mut scalars = PointData::new();
    let mut vectors = VectorData::new();
    let mut ids = None;
    let mut decoded = Vec::new();
    for da in piece.data.point.into_iter().filter_map(|a| match a {
        Attribute::DataArray(da) => Some(da),
        _ => None,
    }) {
        let name = da.name;
        if decoded.contains(&name) {
            return Err(bad(format!("point array `{name}` appears twice")));
        }
        let comps = da.elem.num_comp() as usize;
        if da.data.len() != comps * n {
            return Err(bad(format!(
                "point array `{name}` has {} values for {n} points of {comps} components",
                da.data.len()
            )));
        }
        if name == ID {
            let integer = !matches!(da.data, IOBuffer::F32(_) | IOBuffer::F64(_));
            let values = da.data.cast_into::<u64>().filter(|_| integer && comps == 1);
            ids = Some(values.ok_or_else(|| {
                bad(format!(
                    "point array `{ID}` is not one non-negative integer a point"
                ))
            })?);
        } else {
            let values = da
                .data
                .cast_into::<f64>()
                .ok_or_else(|| bad(format!("point array `{name}` is not numeric")))?;
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "point array `{name}` is {} at point {k}",
                    values[k / comps * comps..][..comps]
                        .iter()
                        .map(|v| v.to_string())
                        .collect::<Vec<_>>()
                        .join(" "),
                    k = k / comps
                )));
            }
            match comps {
                1 => scalars.push((name.clone(), values)),
                3 => vectors.push((
                    name.clone(),
                    values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
                )),
                _ => {
                    return Err(bad(format!(
                        "point array `{name}` has {comps} components; a particle file has scalars (1) and vectors (3)"
                    )))
                }
            }
        }
        decoded.push(name);
    }
    if let Some(name) = header.point_arrays.iter().find(|a| !decoded.contains(a)) {
        return Err(bad(format!(
            "point array `{name}` cannot be decoded (truncated or corrupt data, or not {n} values)"
        )));
    }
    let ids = ids.ok_or_else(|| bad(format!("no point array `{ID}` (the particle ids)")))?;
    Ok((points, scalars, vectors, ids))
}

/// Refuse vertex cells other than one a particle: each point in exactly one cell of one point.
fn check_vertices(n: usize, verts: Option<VertexNumbers>) -> Result<(), String> {
    let (connectivity, offsets) = verts.map(|v| v.into_xml()).unwrap_or_default();
    let one_each = offsets.len() == n && offsets.iter().zip(1u64..).all(|(&o, k)| o == k);
    let mut seen = vec![false; n];
    let covers = connectivity.len() == n
        && connectivity.iter().all(|&j| {
            let fresh = (j as usize) < n && !seen[j as usize];
            if fresh {
                seen[j as usize] = true;
            }
            fresh
        });
    if !(one_each && covers) {
        return Err(format!(
            "{} vertex cells over {} vertex entries for {n} points: not one vertex a particle",
            offsets.len(),
            connectivity.len()
        ));
    }
    Ok(())
}

/// What the XML of a particle .vtp declares: the point count and the names of its point arrays.
#[derive(Debug, PartialEq)]
struct Header {
    points: usize,
    point_arrays: Vec<String>,
}

/// Walk the elements of a particle .vtp (the array contents skipped unread) and check its
/// outline: `<VTKFile type="PolyData">` around one `<PolyData>` with one `<Piece>` whose
/// `NumberOfVerts` is its `NumberOfPoints` (at most 2⁴⁰) and which has no lines, strips or
/// polygons, no cell data, and every element closed.
fn scan(bytes: &[u8]) -> Result<Header, String> {
    let mut root = false;
    let mut pieces = 0;
    let mut points = 0usize;
    let mut point_arrays = Vec::new();
    let open = walk(bytes, |at, stack, item| {
        let Item::Element { element, empty } = item else {
            return Ok(());
        };
        let fault = |m: String| (at, m);
        let attr = |key: &str| attribute(element, key).map_err(fault);
        let count = |key: &str| -> Result<usize, (usize, String)> {
            match attr(key)? {
                None => Ok(0),
                Some(text) => text
                    .trim()
                    .parse::<u64>()
                    .ok()
                    .filter(|&c| c <= 1 << 40)
                    .map(|c| c as usize)
                    .ok_or_else(|| {
                        fault(format!("<Piece {key}=\"{text}\">: not a count up to 2^40"))
                    }),
            }
        };
        match (stack.len(), xml::name(element).as_str()) {
            (0, "VTKFile") => {
                let kind = attr("type")?.unwrap_or_default();
                if kind != "PolyData" {
                    return Err(fault(format!(
                        "<VTKFile type=\"{kind}\">: not a PolyData (.vtp) file"
                    )));
                }
                root = true;
            }
            (2, "Piece") if stack[1] == "PolyData" => {
                pieces += 1;
                if pieces > 1 {
                    return Err(fault("more than one <Piece>; a snapshot has one".into()));
                }
                points = count("NumberOfPoints")?;
                let verts = count("NumberOfVerts")?;
                let surface: usize = ["NumberOfLines", "NumberOfStrips", "NumberOfPolys"]
                    .into_iter()
                    .map(count)
                    .sum::<Result<usize, _>>()?;
                if surface > 0 {
                    return Err(fault(
                        "lines, strips or polygons: a surface mesh, not a particle snapshot".into(),
                    ));
                }
                if verts != points {
                    return Err(fault(format!(
                        "{verts} vertex cells for {points} points: not one vertex a particle"
                    )));
                }
            }
            (3, "CellData") if !empty => {
                return Err(fault(
                    "cell data in a snapshot, which has point data only".into(),
                ))
            }
            (4, "DataArray") if stack[3] == "PointData" => {
                point_arrays.push(attr("Name")?.unwrap_or_default());
            }
            _ => {}
        }
        Ok(())
    })
    .map_err(|(at, m)| format!("{m} (at byte {at})"))?;
    if !root {
        return Err("no <VTKFile type=\"PolyData\"> element; not a .vtp file".into());
    }
    if let Some(last) = open.last() {
        return Err(format!("truncated: <{last}> is not closed"));
    }
    if pieces == 0 {
        return Err("no <Piece> in <PolyData>".into());
    }
    Ok(Header {
        points,
        point_arrays,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    /// Seven particles off any lattice, two scalars, a velocity and ids that are not 0..n.
    #[allow(clippy::type_complexity)]
    fn sample() -> (Vec<[f64; 3]>, Vec<f64>, Vec<f64>, Vec<[f64; 3]>, Vec<u64>) {
        let points = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.5, 0.0],
            [0.1, 0.2, 0.3],
            [-1.25e-7, 3.0e9, std::f64::consts::PI],
            [f64::MIN_POSITIVE, -0.0, 1.0 / 3.0],
            [2.0, 2.0, 2.0],
            [0.7, -0.3, 1e300],
        ];
        let c = (0..7).map(|i| (i as f64 * 0.37).sin() / 3.0).collect();
        let mu = (0..7).map(|i| 1.0 / (i as f64 + 3.0) - 1e-12).collect();
        let v = (0..7)
            .map(|i| [i as f64 * 0.1, -(i as f64) / 7.0, 1e-300])
            .collect();
        let ids = vec![42, 7, 0, u64::MAX, 1 << 53 | 1, 3, 9];
        (points, c, mu, v, ids)
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn particles_round_trip_bitwise() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p_000000.vtp");
        let (points, c, mu, v, ids) = sample();
        write_particles_vtp(
            &path,
            &points,
            &[("c", &c), ("mu", &mu)],
            &[("velocity", &v)],
            &ids,
        )
        .unwrap();
        assert!(!dir.path().join("p_000000.vtp.tmp").exists());
        let (p, s, vec, id) = read_particles_vtp(&path).unwrap();
        assert_eq!(bits(&p.concat()), bits(&points.concat()));
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].0.as_str(), bits(&s[0].1)), ("c", bits(&c)));
        assert_eq!((s[1].0.as_str(), bits(&s[1].1)), ("mu", bits(&mu)));
        assert_eq!(vec.len(), 1);
        assert_eq!(vec[0].0, "velocity");
        assert_eq!(bits(&vec[0].1.concat()), bits(&v.concat()));
        assert_eq!(id, ids);

        // No arrays but the ids, and no particles at all.
        write_particles_vtp(&path, &points[..2], &[], &[], &[5, 6]).unwrap();
        let (p, s, vec, id) = read_particles_vtp(&path).unwrap();
        assert_eq!(
            (p, s, vec, id),
            (points[..2].to_vec(), vec![], vec![], vec![5, 6])
        );
        write_particles_vtp(&path, &[], &[("c", &[])], &[("velocity", &[])], &[]).unwrap();
        let (p, s, vec, id) = read_particles_vtp(&path).unwrap();
        assert!(p.is_empty() && id.is_empty());
        assert_eq!(s, vec![("c".to_string(), vec![])]);
        assert_eq!(vec, vec![("velocity".to_string(), vec![])]);
    }

    /// What ParaView needs: vertex cells (else nothing is drawn and Glyph has no input points),
    /// counts on the piece, a 3-component active vector array and an integer id array.
    #[test]
    fn the_file_is_polydata_paraview_can_glyph() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.vtp");
        let (points, c, _, v, ids) = sample();
        write_particles_vtp(&path, &points, &[("c", &c)], &[("velocity", &v)], &ids).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("<?xml"), "{text}");
        assert!(text.contains("<VTKFile type=\"PolyData\""), "{text}");
        assert!(
            text.contains("NumberOfPoints=\"7\"") && text.contains("NumberOfVerts=\"7\""),
            "{text}"
        );
        for absent in [
            "NumberOfPolys=\"7\"",
            "<Polys",
            "<Lines",
            "<Strips",
            "<CellData>",
        ] {
            assert!(!text.contains(absent), "{absent}: {text}");
        }
        let verts = &text[text.find("<Verts>").expect("<Verts>")..text.find("</Verts>").unwrap()];
        assert!(
            verts.contains("Name=\"connectivity\"") && verts.contains("Name=\"offsets\""),
            "{verts}"
        );
        assert!(text.contains("Vectors=\"velocity\""), "{text}");
        let array = |name: &str| {
            let at = text.find(&format!("Name=\"{name}\"")).unwrap();
            let start = text[..at].rfind("<DataArray").unwrap();
            text[start..at + text[at..].find('>').unwrap()].to_string()
        };
        assert!(array("velocity").contains("NumberOfComponents=\"3\""));
        assert!(array("velocity").contains("type=\"Float64\""));
        assert!(array("c").contains("type=\"Float64\""));
        assert!(array("id").contains("type=\"UInt64\""), "{}", array("id"));

        // vtkio's own reading: one vertex cell per particle, 0..n in order.
        let vtk = Vtk::import(&path).unwrap();
        let DataSet::PolyData { pieces, .. } = vtk.data else {
            panic!("not PolyData")
        };
        let Piece::Inline(p) = &pieces[0] else {
            panic!("not inline")
        };
        let (conn, offsets) = p.verts.clone().unwrap().into_xml();
        assert_eq!(conn, (0..7).collect::<Vec<u64>>());
        assert_eq!(offsets, (1..=7).collect::<Vec<u64>>());
        assert!(p.polys.is_none() && p.lines.is_none() && p.strips.is_none());

        // An empty file still has its counts (VTK's reader needs NumberOfPoints).
        write_particles_vtp(&path, &[], &[], &[], &[]).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("NumberOfPoints=\"0\" NumberOfVerts=\"0\""),
            "{text}"
        );
    }

    #[test]
    fn the_writer_refuses_before_writing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.vtp");
        let (points, c, _, v, ids) = sample();
        let mut nan_point = points.clone();
        nan_point[3][1] = f64::NAN;
        let mut inf_c = c.clone();
        inf_c[2] = f64::NEG_INFINITY;
        let mut nan_v = v.clone();
        nan_v[6][2] = f64::NAN;
        let refused = |p: &[[f64; 3]],
                       s: &[(&str, &[f64])],
                       vec: &[(&str, &[[f64; 3]])],
                       id: &[u64],
                       what: &str| {
            let e = write_particles_vtp(&path, p, s, vec, id).unwrap_err();
            assert!(matches!(e, OutputError::Invalid { .. }), "{e:?}");
            let e = e.to_string();
            assert!(e.contains(what) && e.contains("bad.vtp"), "{what}: {e}");
            assert!(!path.exists() && !dir.path().join("bad.vtp.tmp").exists());
        };
        let ok: &[(&str, &[f64])] = &[("c", &c)];
        let okv: &[(&str, &[[f64; 3]])] = &[("velocity", &v)];
        refused(&nan_point, ok, okv, &ids, "particle 3");
        refused(
            &points,
            &[("c", &c[..6])],
            okv,
            &ids,
            "'c' has 6 values, expected 7",
        );
        refused(
            &points,
            &[("c", &inf_c)],
            okv,
            &ids,
            "'c' is -inf at particle 2",
        );
        refused(&points, &[("", &c)], okv, &ids, "empty name");
        refused(
            &points,
            &[("c", &c), ("c", &c)],
            okv,
            &ids,
            "duplicate point data array 'c'",
        );
        refused(
            &points,
            ok,
            &[("velocity", &v[..3])],
            &ids,
            "'velocity' has 3 values",
        );
        refused(&points, ok, &[("velocity", &nan_v)], &ids, "at particle 6");
        refused(
            &points,
            ok,
            &[("", &v)],
            &ids,
            "vector array with empty name",
        );
        refused(
            &points,
            ok,
            &[("c", &v)],
            &ids,
            "duplicate point data array 'c'",
        );
        refused(
            &points,
            &[("id", &c)],
            okv,
            &ids,
            "'id' is the particle ids' name",
        );
        refused(
            &points,
            ok,
            &[("id", &v)],
            &ids,
            "'id' is the particle ids' name",
        );
        refused(&points, ok, okv, &ids[..6], "6 ids for 7 particles");
        refused(&points, ok, okv, &[], "0 ids for 7 particles");
    }

    /// Damaged, foreign and surface files: Malformed, naming the file and the fault.
    #[test]
    fn damaged_and_foreign_files_are_refused_with_the_cause() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.vtp");
        let (points, c, mu, v, ids) = sample();
        write_particles_vtp(
            &path,
            &points,
            &[("c", &c), ("mu", &mu)],
            &[("velocity", &v)],
            &ids,
        )
        .unwrap();
        let good = fs::read_to_string(&path).unwrap();
        let mesh = dir.path().join("mesh.vtp");
        crate::io::write_vtp(&mesh, &points[..3], &[], &[[0, 1, 2]]).unwrap();
        let vtu = dir.path().join("u.vtu");
        crate::io::write_vtu(&vtu, &points, &[("c", &c)]).unwrap();
        let mu_at = good.find("Name=\"mu\"").unwrap();
        let data_at = mu_at + good[mu_at..].find('>').unwrap() + 1;
        let cut = format!("{}{}", &good[..data_at + 20], &good[data_at + 60..]);
        // Values the writer refuses, rendered without its checks.
        let unchecked = |points: &[[f64; 3]], c: &[f64]| {
            let bytes = render(&path, points, &[("c", c)], &[], &ids).unwrap();
            String::from_utf8(bytes).unwrap()
        };
        let mut nan_c = c.clone();
        nan_c[4] = f64::NAN;
        let mut inf_point = points.clone();
        inf_point[1][0] = f64::INFINITY;
        let id_float = good.replace(
            "type=\"UInt64\" Name=\"id\"",
            "type=\"Float64\" Name=\"id\"",
        );
        assert_ne!(id_float, good, "the id array's tag: {good}");
        for (text, what) in [
            (
                good[..data_at + 30].to_string(),
                "truncated: <DataArray> is not closed",
            ),
            (good[..good.len() - 12].to_string(), "not well-formed"),
            (fs::read_to_string(&mesh).unwrap(), "a surface mesh"),
            (fs::read_to_string(&vtu).unwrap(), "not a PolyData"),
            (cut, "`mu` cannot be decoded"),
            (
                good.replace("NumberOfVerts=\"7\"", "NumberOfVerts=\"6\""),
                "6 vertex cells for 7 points",
            ),
            (good.replace("<PointData", "<CellData"), "cell data"),
            (
                good.replace("Name=\"id\"", "Name=\"ident\""),
                "no point array `id`",
            ),
            (
                good.replace("Name=\"mu\"", "Name=\"c\""),
                "`c` appears twice",
            ),
            (id_float, "`id` is not one non-negative integer"),
            (unchecked(&points, &nan_c), "`c` is NaN at point 4"),
            (
                unchecked(&inf_point, &c),
                "point 1 at [inf, 0.5, 0.0] is not finite",
            ),
            ("garbage".to_string(), "not a .vtp"),
            (String::new(), "not a .vtp"),
        ] {
            fs::write(&path, &text).unwrap();
            let err = read_particles_vtp(&path).unwrap_err();
            assert!(matches!(err, OutputError::Malformed { .. }), "{err:?}");
            let msg = err.to_string();
            assert!(msg.contains("d.vtp") && msg.contains(what), "{what}: {msg}");
        }
        assert!(read_particles_vtp(&dir.path().join("missing.vtp"))
            .unwrap_err()
            .to_string()
            .contains("cannot read"));
    }
}
