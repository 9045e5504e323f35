//! VTK XML ImageData snapshots (.vti): the lattice written as what it is, a uniform grid, so that
//! ParaView's Contour, Slice and Clip filters work on a snapshot directly (on the vertex cells of
//! the older [`super::vtu`] files they find nothing). In 3D that is how a ParaView user gets the
//! c = ½ isosurface.
//!
//! The grid's origin is the position of particle 0, its spacing the lattice spacing (on every
//! axis, the unused ones of a 1D or 2D lattice included) and its extent `0..=n−1` per axis; the
//! point data are Float64 arrays in the scene's particle order, which is VTK's point order (axis
//! 0 fastest). Written with vtkio: base64 inline, little endian, UInt64 headers, uncompressed, so
//! a file is 4/3 of its raw f64 arrays plus a short header. vtkio keeps the origin and spacing in
//! f32, so the geometry is written to f32 precision (the shortest decimal that rounds to it: a
//! spacing of 0.1 is written "0.1"); the arrays are f64 and read back bitwise.
//!
//! Reading: the XML is scanned with quick-xml before vtkio decodes it, for the two things vtkio
//! does not report: an extent that is not a grid (which vtkio's arithmetic does not guard), and
//! a point array it could not decode (vtkio drops such an array without a word, so a truncated
//! file would otherwise read as a snapshot without that field).

use std::path::Path;

use vtkio::model::{ByteOrder, DataSet, Extent, ImageDataPiece, Piece, Version, Vtk};

use super::vtk::PointData;
use super::vtk::{check_point_data, encode, parse, point_arrays, point_attributes, read_bytes};
use super::xml::{self, attribute, walk, Item};
use super::{invalid, malformed, write_atomic, OutputError};

/// A uniform grid: `counts[a]` points along axis `a` (1 on the axes a lattice lacks), the first
/// at `origin`, `spacing[a]` apart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageGrid {
    pub counts: [usize; 3],
    pub origin: [f64; 3],
    pub spacing: [f64; 3],
}

impl ImageGrid {
    /// The grid of a lattice of `counts` (1 to 3 axes) particles `spacing` apart, particle
    /// `(i0, i1, ..)` at `((i0 + ½)·spacing, ..)` as in [`crate::geometry::Lattice`].
    pub fn lattice(counts: &[usize], spacing: f64) -> ImageGrid {
        let mut grid = ImageGrid {
            counts: [1; 3],
            origin: [0.0; 3],
            spacing: [spacing; 3],
        };
        for (a, &n) in counts.iter().take(3).enumerate() {
            grid.counts[a] = n;
            grid.origin[a] = 0.5 * spacing;
        }
        grid
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.counts.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Position of point `(i0, i1, i2)` (index `i0 + n0·(i1 + n1·i2)`).
    pub fn position(&self, mut k: usize) -> [f64; 3] {
        let mut x = self.origin;
        for (a, xa) in x.iter_mut().enumerate() {
            let i = k % self.counts[a];
            k /= self.counts[a];
            *xa += i as f64 * self.spacing[a];
        }
        x
    }

    /// Every point's position, in point order.
    pub fn positions(&self) -> Vec<[f64; 3]> {
        (0..self.len()).map(|k| self.position(k)).collect()
    }

    /// Refuse, naming `path`, a grid read from a file that is not `self` to the precision a .vti
    /// holds: the same counts, and the origin and spacing equal once rounded to f32.
    pub(crate) fn check_file_grid(&self, path: &Path, file: &ImageGrid) -> Result<(), OutputError> {
        let shape = |g: &ImageGrid| {
            g.counts
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(" × ")
        };
        if file.counts != self.counts {
            return Err(malformed(
                path,
                None,
                format!(
                    "a {} grid, the scene's lattice is {}",
                    shape(file),
                    shape(self)
                ),
            ));
        }
        let f32_eq = |a: &[f64; 3], b: &[f64; 3]| (0..3).all(|k| a[k] as f32 == b[k] as f32);
        if !f32_eq(&file.origin, &self.origin) || !f32_eq(&file.spacing, &self.spacing) {
            return Err(malformed(
                path,
                None,
                format!(
                    "grid origin {:?} and spacing {:?}, the scene's lattice has origin {:?} and spacing {:?}",
                    file.origin, file.spacing, self.origin, self.spacing
                ),
            ));
        }
        Ok(())
    }
}

/// Write one VTK XML ImageData (.vti) file: the grid, and one Float64 scalar point-data array per
/// `(name, values)` entry, each with one value a grid point in point order. Written atomically.
pub fn write_vti(
    path: &Path,
    grid: &ImageGrid,
    point_data: &[(&str, &[f64])],
) -> Result<(), OutputError> {
    let n = grid.len();
    if grid.counts.iter().any(|&c| c == 0 || c > i32::MAX as usize) {
        return Err(invalid(
            path,
            format!(
                "grid counts {:?}: each must be 1 to {}",
                grid.counts,
                i32::MAX
            ),
        ));
    }
    check_point_data(path, n, point_data)?;
    let last = |a: usize| grid.counts[a] as i32 - 1;
    let extent = Extent::Ranges([0..=last(0), 0..=last(1), 0..=last(2)]);
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        byte_order: ByteOrder::LittleEndian,
        title: String::new(),
        file_path: None,
        data: DataSet::ImageData {
            extent: extent.clone(),
            origin: grid.origin.map(|x| x as f32),
            spacing: grid.spacing.map(|x| x as f32),
            meta: None,
            pieces: vec![Piece::Inline(Box::new(ImageDataPiece {
                extent,
                data: point_attributes(point_data),
            }))],
        },
    };
    let bytes = encode(path, vtk, 512 + n * point_data.len() * 11)?;
    write_atomic(path, &bytes)
}

/// Read back a .vti as [`write_vti`] writes it (one piece, extent from 0, point data only) with
/// vtkio's reader: the grid and every point array (converted to f64, in file order). Every
/// failure, a missing file included, is [`OutputError::Malformed`] naming the file and the fault.
pub fn read_vti(path: &Path) -> Result<(ImageGrid, PointData), OutputError> {
    let bad = |msg: String| malformed(path, None, msg);
    let bytes = read_bytes(path)?;
    let header = scan(&bytes).map_err(bad)?;
    let vtk = parse(path, &bytes)?;
    let DataSet::ImageData {
        origin,
        spacing,
        pieces,
        ..
    } = vtk.data
    else {
        return Err(bad("not an ImageData file".into()));
    };
    let grid = ImageGrid {
        counts: header.counts,
        origin: origin.map(f64::from),
        spacing: spacing.map(f64::from),
    };
    let Some(Piece::Inline(piece)) = pieces.into_iter().next() else {
        return Err(bad("the piece is not inline".into()));
    };
    let arrays = point_arrays(path, piece.data.point)?;
    let n = grid.len();
    for name in &header.point_arrays {
        match arrays.iter().find(|(a, _)| a == name) {
            None => {
                return Err(bad(format!(
                    "point array `{name}` cannot be decoded (truncated or corrupt data, or not {n} values)"
                )))
            }
            Some((_, v)) if v.len() != n => {
                return Err(bad(format!(
                    "point array `{name}` has {} values for {n} points (more than one component?)",
                    v.len()
                )))
            }
            Some(_) => {}
        }
    }
    Ok((grid, arrays))
}

/// A snapshot of any format, by its extension: the points' positions and the point arrays
/// (`.vti` through [`read_vti`], `.vtu`, written by older versions, through
/// [`super::read_vtu`], and a particle `.vtp` through [`super::read_particles_vtp`], of which
/// the scalar arrays are the point arrays: its vectors and ids are left out).
pub fn read_snapshot(path: &Path) -> Result<(Vec<[f64; 3]>, PointData), OutputError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("vti") => {
            let (grid, arrays) = read_vti(path)?;
            Ok((grid.positions(), arrays))
        }
        Some("vtu") => super::read_vtu(path),
        Some("vtp") => {
            let (points, scalars, _, _) = super::read_particles_vtp(path)?;
            Ok((points, scalars))
        }
        _ => Err(not_a_snapshot(path)),
    }
}

/// The refusal of a file that is neither a .vti nor a .vtu.
pub(crate) fn not_a_snapshot(path: &Path) -> OutputError {
    malformed(
        path,
        None,
        "not a snapshot file: expected a .vti (or a .vtu, written by older versions)",
    )
}

/// What the XML of a .vti declares: the grid's counts and the names of its point arrays.
#[derive(Debug, PartialEq)]
struct Header {
    counts: [usize; 3],
    point_arrays: Vec<String>,
}

/// Walk the elements of a .vti (the array contents are skipped unread) and check its outline:
/// `<VTKFile type="ImageData">` around one `<ImageData>` whose `WholeExtent` is six integers
/// `0 n0−1 0 n1−1 0 n2−1` (a grid of at most 2⁴⁰ points, so that nothing downstream overflows),
/// one `<Piece>` with the same extent, no cell data, and every element closed.
fn scan(bytes: &[u8]) -> Result<Header, String> {
    let mut root = false;
    let mut whole: Option<[i64; 6]> = None;
    let mut pieces = 0;
    let mut point_arrays = Vec::new();
    let open = walk(bytes, |at, stack, item| {
        let Item::Element { element, empty } = item else {
            return Ok(());
        };
        let fault = |m: String| (at, m);
        let attr = |key: &str| attribute(element, key).map_err(fault);
        match (stack.len(), xml::name(element).as_str()) {
            (0, "VTKFile") => {
                let kind = attr("type")?.unwrap_or_default();
                if kind != "ImageData" {
                    return Err(fault(format!(
                        "<VTKFile type=\"{kind}\">: not an ImageData (.vti) file"
                    )));
                }
                root = true;
            }
            (1, "ImageData") => {
                let text = attr("WholeExtent")?
                    .ok_or_else(|| fault("<ImageData> without a `WholeExtent` attribute".into()))?;
                whole = Some(parse_extent(&text).map_err(fault)?);
            }
            (2, "Piece") => {
                pieces += 1;
                if pieces > 1 {
                    return Err(fault("more than one <Piece>; a snapshot has one".into()));
                }
                if let Some(text) = attr("Extent")? {
                    if Some(parse_extent(&text).map_err(fault)?) != whole {
                        return Err(fault(format!(
                            "<Piece Extent=\"{text}\"> is not the whole extent"
                        )));
                    }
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
        return Err("no <VTKFile type=\"ImageData\"> element; not a .vti file".into());
    }
    if let Some(last) = open.last() {
        return Err(format!("truncated: <{last}> is not closed"));
    }
    let whole = whole.ok_or("no <ImageData> element")?;
    if pieces == 0 {
        return Err("no <Piece> in <ImageData>".into());
    }
    Ok(Header {
        counts: [0, 1, 2].map(|a| whole[2 * a + 1] as usize + 1),
        point_arrays,
    })
}

/// Six integers `0 n0−1 0 n1−1 0 n2−1`, each count at least 1 and their product at most 2⁴⁰.
fn parse_extent(text: &str) -> Result<[i64; 6], String> {
    let refuse = || {
        format!("extent \"{text}\" is not `0 n0-1 0 n1-1 0 n2-1` with every count from 1, at most 2^40 points")
    };
    let values: Vec<i64> = text
        .split_whitespace()
        .map(|v| v.parse::<i32>().map(i64::from))
        .collect::<Result<_, _>>()
        .map_err(|_| refuse())?;
    let extent: [i64; 6] = values.try_into().map_err(|_| refuse())?;
    let mut points: i64 = 1;
    for a in 0..3 {
        let (lo, hi) = (extent[2 * a], extent[2 * a + 1]);
        if lo != 0 || hi < 0 {
            return Err(refuse());
        }
        points = points.saturating_mul(hi + 1);
    }
    if points > 1 << 40 {
        return Err(refuse());
    }
    Ok(extent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    /// A 5 × 4 × 3 grid and two fields with values that round-trip only if stored as f64.
    fn sample() -> (ImageGrid, Vec<f64>, Vec<f64>) {
        let grid = ImageGrid::lattice(&[5, 4, 3], 0.1);
        let c: Vec<f64> = (0..60).map(|i| (i as f64 * 0.37).sin() / 3.0).collect();
        let mu: Vec<f64> = (0..60)
            .map(|i| match i {
                0 => f64::MIN_POSITIVE,
                1 => -0.0,
                2 => 1e300,
                _ => 1.0 / (i as f64 + 3.0) - 1e-12,
            })
            .collect();
        (grid, c, mu)
    }

    /// [`sample`] written to `file` in a fresh directory (kept alive by the returned guard).
    fn written(
        file: &str,
    ) -> (
        tempfile::TempDir,
        std::path::PathBuf,
        ImageGrid,
        Vec<f64>,
        Vec<f64>,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(file);
        let (grid, c, mu) = sample();
        write_vti(&path, &grid, &[("c", &c), ("mu", &mu)]).unwrap();
        (dir, path, grid, c, mu)
    }

    #[test]
    fn vti_roundtrip_is_bitwise_and_the_grid_is_the_lattice() {
        let (dir, path, grid, c, mu) = written("s_000000.vti");
        assert!(!dir.path().join("s_000000.vti.tmp").exists());

        let text = fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("<ImageData WholeExtent=\"0 4 0 3 0 2\""),
            "{text}"
        );
        assert!(text.contains("Origin=\"0.05 0.05 0.05\""), "{text}");
        assert!(text.contains("Spacing=\"0.1 0.1 0.1\""), "{text}");

        let (g, arrays) = read_vti(&path).unwrap();
        assert_eq!(g.counts, [5, 4, 3]);
        grid.check_file_grid(&path, &g).unwrap();
        assert_eq!(arrays.len(), 2);
        for ((name, got), (want_name, want)) in arrays.iter().zip([("c", &c), ("mu", &mu)]) {
            assert_eq!(name, want_name);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(got), bits(want), "{name}");
        }
        // Point k of the file is particle k of the lattice: axis 0 fastest.
        let lattice = crate::geometry::Lattice::new(
            vec![5, 4, 3],
            0.1,
            vec![crate::geometry::Boundary::Periodic; 3],
        );
        for k in [0, 1, 5, 21, 59] {
            let (a, b) = (grid.position(k), lattice.position(k));
            assert!(
                (0..3).all(|i| (a[i] - b[i]).abs() < 1e-15),
                "{k}: {a:?} {b:?}"
            );
        }
        // The size: the arrays' base64 (4/3 of 8 bytes a value) and a short header.
        let raw = 2 * 60 * 8;
        assert!(text.len() < raw * 4 / 3 + 1000, "{} bytes", text.len());
    }

    #[test]
    fn a_2d_lattice_is_a_flat_grid() {
        let grid = ImageGrid::lattice(&[3, 2], 1.0);
        assert_eq!(grid.counts, [3, 2, 1]);
        assert_eq!(grid.origin, [0.5, 0.5, 0.0]);
        assert_eq!(grid.position(4), [1.5, 1.5, 0.0]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("flat.vti");
        write_vti(&path, &grid, &[("c", &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])]).unwrap();
        let (points, arrays) = read_snapshot(&path).unwrap();
        assert_eq!(points, grid.positions());
        assert_eq!(
            arrays,
            vec![("c".to_string(), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0])]
        );
    }

    #[test]
    fn a_particle_vtp_is_a_snapshot_of_its_scalars() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.vtp");
        let points = [[0.1, 0.2, 0.0], [0.35, -0.05, 0.0], [0.9, 0.4, 0.0]];
        let v = [[1.0, 0.0, 0.0]; 3];
        crate::io::write_particles_vtp(
            &path,
            &points,
            &[("c", &[0.25, -0.5, 1.0])],
            &[("velocity", &v)],
            &[2, 0, 1],
        )
        .unwrap();
        let (p, arrays) = read_snapshot(&path).unwrap();
        assert_eq!(p, points);
        assert_eq!(arrays, vec![("c".to_string(), vec![0.25, -0.5, 1.0])]);
    }

    #[test]
    fn the_writer_refuses_what_it_cannot_write() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.vti");
        let grid = ImageGrid::lattice(&[2, 2], 1.0);
        let four = [0.0; 4];
        for data in [
            vec![("c", &four[..3])],
            vec![("c", &four[..]), ("c", &four[..])],
            vec![("", &four[..])],
        ] {
            assert!(matches!(
                write_vti(&path, &grid, &data),
                Err(OutputError::Invalid { .. })
            ));
        }
        let empty = ImageGrid::lattice(&[0, 2], 1.0);
        assert!(write_vti(&path, &empty, &[("c", &[])]).is_err());
        assert!(!path.exists());
    }

    #[test]
    fn a_grid_other_than_the_scenes_is_refused() {
        let path = Path::new("x.vti");
        let want = ImageGrid::lattice(&[4, 4], 0.5);
        let ok = ImageGrid {
            // As read back: f32 values widened.
            origin: want.origin.map(|x| (x as f32) as f64),
            ..want
        };
        want.check_file_grid(path, &ok).unwrap();
        for (other, what) in [
            (ImageGrid::lattice(&[4, 5], 0.5), "a 4 × 5 × 1 grid"),
            (ImageGrid::lattice(&[4, 4], 0.25), "spacing"),
            (
                ImageGrid {
                    origin: [0.0; 3],
                    ..want
                },
                "origin",
            ),
        ] {
            let err = want.check_file_grid(path, &other).unwrap_err().to_string();
            assert!(err.contains("x.vti") && err.contains(what), "{err}");
        }
    }

    /// Truncated, foreign and damaged files: a Malformed error naming the file and the fault.
    #[test]
    fn damaged_files_are_refused_with_the_cause() {
        let (dir, path, grid, c, _) = written("d.vti");
        let good = fs::read_to_string(&path).unwrap();
        let vtu = dir.path().join("u.vtu");
        crate::io::write_vtu(&vtu, &grid.positions(), &[("c", &c)]).unwrap();
        // Half of mu's base64 cut out.
        let mu_at = good.find("Name=\"mu\"").unwrap();
        let data_at = mu_at + good[mu_at..].find('>').unwrap() + 1;
        let cut = format!("{}{}", &good[..data_at + 40], &good[data_at + 200..]);
        for (text, what) in [
            (
                good[..data_at + 100].to_string(),
                "truncated: <DataArray> is not closed",
            ),
            (good[..good.len() - 12].to_string(), "not well-formed"),
            (fs::read_to_string(&vtu).unwrap(), "not an ImageData"),
            (cut, "`mu` cannot be decoded"),
            (
                good.replace(
                    "WholeExtent=\"0 4 0 3 0 2\"",
                    "WholeExtent=\"0 4 0 -1 0 2\"",
                ),
                "extent",
            ),
            (
                good.replace("WholeExtent=\"0 4 0 3 0 2\"", "WholeExtent=\"0 4 0 3\""),
                "extent",
            ),
            (
                good.replace(
                    "WholeExtent=\"0 4 0 3 0 2\"",
                    "WholeExtent=\"0 2147483647 0 2147483647 0 2\"",
                ),
                "extent",
            ),
            (
                good.replace("Extent=\"0 4 0 3 0 2\">", "Extent=\"0 3 0 3 0 2\">"),
                "whole extent",
            ),
            (good.replace("<PointData", "<CellData"), "cell data"),
            ("garbage".to_string(), "not a .vti"),
            (String::new(), "not a .vti"),
        ] {
            fs::write(&path, &text).unwrap();
            let err = read_vti(&path).unwrap_err();
            assert!(matches!(err, OutputError::Malformed { .. }), "{err:?}");
            let msg = err.to_string();
            assert!(msg.contains("d.vti") && msg.contains(what), "{what}: {msg}");
        }
        assert!(read_vti(&dir.path().join("missing.vti"))
            .unwrap_err()
            .to_string()
            .contains("cannot read"));
        assert!(read_snapshot(&dir.path().join("a.csv"))
            .unwrap_err()
            .to_string()
            .contains("not a snapshot file"));
    }
}
