//! `sphch figures` on a 3D run writes each snapshot's c = 0.5 isosurface as VTK PolyData and a
//! collection listing them. Read back with vtkio (not through sphch), the triangles' total area
//! equals the `interface` column the run recorded at that time: the run measured it with the
//! area function, the figures with the mesh, two computations of the same surface. A failed write
//! is an error that names the file, not a panic, and leaves no temporary file.

mod common;
use common::sphch;
use sphch::analysis::isosurface::IsoMesh;
use sphch::io::PvdCollection;
use std::f64::consts::PI;
use std::path::Path;
use vtkio::model::{DataSet, Piece, VertexNumbers, Vtk};

/// The ball's radius and centre on the 16³ periodic lattice: across the x seam, so the mesh has
/// triangles drawn past the box edge.
const R0: f64 = 4.5;
const CENTRE: [f64; 3] = [2.3, 8.1, 8.4];
const N: usize = 16;

/// A diffuse ball, c = 0.5 on the sphere (minimum-image distance), between 0.02 and 0.98, as an
/// initial file `x,y,z,c`.
fn ball_csv(path: &Path) {
    let mut s = String::from("x,y,z,c\n");
    let l = N as f64;
    for k in 0..N {
        for j in 0..N {
            for i in 0..N {
                let p = [i, j, k].map(|a| a as f64 + 0.5);
                let d = [0, 1, 2].map(|a| {
                    let d = p[a] - CENTRE[a];
                    d - l * (d / l).round()
                });
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let c = 0.02 + 0.96 * (0.5 + 0.5 * ((R0 - r) / 1.5).tanh());
                s.push_str(&format!("{},{},{},{c:?}\n", p[0], p[1], p[2]));
            }
        }
    }
    std::fs::write(path, s).unwrap();
}

/// A .vtp's points and triangles, read with vtkio.
fn read_vtp(path: &Path) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let vtk = Vtk::import(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let DataSet::PolyData { pieces, .. } = vtk.data else {
        panic!("{}: not PolyData", path.display())
    };
    assert_eq!(pieces.len(), 1);
    let Piece::Inline(p) = pieces.into_iter().next().unwrap() else {
        panic!("not inline")
    };
    let xyz = p.points.cast_into::<f64>().unwrap();
    let points: Vec<[f64; 3]> = xyz.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let Some(VertexNumbers::XML {
        connectivity,
        offsets,
    }) = p.polys
    else {
        panic!("no polygons")
    };
    // Every polygon a triangle.
    assert_eq!(connectivity.len(), 3 * offsets.len());
    for (k, o) in offsets.iter().enumerate() {
        assert_eq!(*o as usize, 3 * (k + 1));
    }
    // The normals ParaView shades with: one unit vector per point.
    let Some(vtkio::model::Attribute::DataArray(g)) = p.data.point.first() else {
        panic!("no point data")
    };
    assert_eq!(g.name, "Normals");
    let g = g.data.clone().cast_into::<f64>().unwrap();
    assert_eq!(g.len(), xyz.len());
    for u in g.chunks_exact(3) {
        assert!(
            (u[0] * u[0] + u[1] * u[1] + u[2] * u[2] - 1.0).abs() < 1e-12,
            "{u:?}"
        );
    }
    let tris = connectivity
        .chunks_exact(3)
        .map(|t| [t[0] as usize, t[1] as usize, t[2] as usize])
        .collect();
    (points, tris)
}

/// `timeseries.csv`'s `(t, interface)` rows.
fn recorded(dir: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (t, a) = (col("t"), col("interface"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[t], v[a])
        })
        .collect()
}

#[test]
fn figures_writes_each_snapshots_isosurface_with_the_recorded_area() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("ball.csv");
    ball_csv(&csv);
    let dir = tmp.path().join("run");
    let path = format!("initial.path={:?}", csv.display().to_string());
    let o = sphch()
        .args([
            "run",
            concat!(env!("CARGO_MANIFEST_DIR"), "/configs/validation.toml"),
        ])
        .args(["--quiet", "--out"])
        .arg(&dir)
        .args(["--set", "domain.particles=[16,16,16]"])
        .args([
            "--set",
            "domain.boundary=[\"periodic\",\"periodic\",\"periodic\"]",
        ])
        .args(["--set", "initial.kind=file", "--set", &path])
        .args(["--set", "time.t_end=2.0", "--set", "output.every=0.5"])
        .args([
            "--set",
            "output.vtk_every=1.0",
            "--set",
            "output.vtk_times=[]",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = sphch().arg("figures").arg(&dir).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let snapshots = PvdCollection::load(&dir.join("validation.pvd")).unwrap();
    let surfaces = PvdCollection::load(&dir.join("validation-isosurface.pvd")).unwrap();
    let times: Vec<f64> = snapshots.entries().iter().map(|e| e.0).collect();
    assert_eq!(times, [0.0, 1.0, 2.0]);
    assert_eq!(
        surfaces.entries().iter().map(|e| e.0).collect::<Vec<_>>(),
        times
    );
    let rows = recorded(&dir);
    for (k, (t, file)) in surfaces.entries().iter().enumerate() {
        assert_eq!(file, &format!("validation-isosurface_{k:06}.vtp"));
        let (points, tris) = read_vtp(&dir.join(file));
        let mesh = IsoMesh {
            vertices: points,
            normals: Vec::new(),
            triangles: tris,
        };
        let a = mesh.area();
        let want = rows.iter().find(|r| r.0 == *t).expect("a row at t").1;
        let rel = (a - want).abs() / want;
        println!(
            "t = {t}: {} points, {} triangles, area {a}, recorded {want}, rel diff {rel:e}",
            mesh.vertices.len(),
            mesh.triangles.len()
        );
        assert!(rel < 1e-9, "t = {t}: mesh area {a}, recorded {want}");
        // The initial ball is the sphere of radius r0: 4π r0² within 2 % (the discretisation's
        // own error is in the unit tests); later the diffuse interface relaxes.
        if *t == 0.0 {
            assert!((a / (4.0 * PI * R0 * R0) - 1.0).abs() < 2e-2, "t = 0: {a}");
        }
        // Drawn in place: inside the particles' span, reaching past the box edge x = 16 only
        // through the seam's cells (at most to the first layer's image at 16.5).
        let lo = mesh
            .vertices
            .iter()
            .flatten()
            .fold(f64::INFINITY, |a, &x| a.min(x));
        let hi = mesh
            .vertices
            .iter()
            .flatten()
            .fold(0.0f64, |a, &x| a.max(x));
        assert!(
            lo >= 0.5 && hi <= 16.5 && hi > 16.0,
            "t = {t}: [{lo}, {hi}]"
        );
    }
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");

    // A file that cannot be written (a directory in its place): exit 1 with the file named,
    // no panic, no temporary file, the directory untouched.
    std::fs::remove_file(dir.join("validation-isosurface_000001.vtp")).unwrap();
    std::fs::create_dir(dir.join("validation-isosurface_000001.vtp")).unwrap();
    let o = sphch().arg("figures").arg(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("validation-isosurface_000001.vtp"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!dir.join("validation-isosurface_000001.vtp.tmp").exists());
    assert!(dir.join("validation-isosurface_000001.vtp").is_dir());
}
