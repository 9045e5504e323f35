//! Interface area of a phase field on a 3D particle lattice: the area of the isosurface
//! `c = level`, the 3D counterpart of [`super::interface::contour_length`].
//!
//! Coarsening in 3D is read off the total interface area, as in 2D off the iso-line length.
//! The surface is extracted by **marching tetrahedra**: each lattice cell (8 neighbouring
//! particles) is split into the six tetrahedra of the Kuhn (Freudenthal) triangulation, all
//! sharing the cell's main diagonal, and c is interpolated linearly inside each tetrahedron.
//! The isosurface of that interpolant is one planar triangle or quadrilateral per crossed
//! tetrahedron. Why tetrahedra rather than marching cubes: the piecewise-linear interpolant
//! has no ambiguous cases (no saddle tables to get wrong), the triangulation is the same in
//! every cell, so neighbouring cells share their faces' pieces and the surface is closed, and
//! a field linear in x, y, z gives its plane exactly. The area of a sphere converges at second
//! order in spacing / radius (measured in the tests).

use rayon::prelude::*;

/// The six tetrahedra of a unit cell, as corner numbers (bit 0 = +x, bit 1 = +y, bit 2 = +z):
/// for each order (a, b, c) of the axes the path 0 → e_a → e_a + e_b → (1, 1, 1).
const TETRAHEDRA: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// Area (in length units squared) of the isosurface `c = level` on an `n[0] × n[1] × n[2]`
/// lattice (index `ix + n0·(iy + n1·iz)`, the order of the scene's particles), `spacing` apart.
///
/// On a periodic axis the cells across the seam are included, so a pattern crossing it is
/// measured as if it sat in the middle; on a free axis they are not, and the surface stops at
/// the outermost particle layer (as the 2D iso-line does). Corners with `c >= level` count as
/// inside: values exactly at the level are well defined and nothing divides by zero.
///
/// Summed per z-slab in parallel and then in slab order, so the result does not depend on the
/// thread count (the `interface` column of a resumed run repeats bitwise).
pub fn isosurface_area(
    c: &[f64],
    n: [usize; 3],
    spacing: f64,
    periodic: [bool; 3],
    level: f64,
) -> f64 {
    assert_eq!(c.len(), n[0] * n[1] * n[2], "field length must be nx*ny*nz");
    let cells = |a: usize| {
        if periodic[a] {
            n[a]
        } else {
            n[a].saturating_sub(1)
        }
    };
    let (cx, cy, cz) = (cells(0), cells(1), cells(2));
    let slabs: Vec<f64> = (0..cz)
        .into_par_iter()
        .map(|k| {
            let k1 = if k + 1 == n[2] { 0 } else { k + 1 };
            let mut sum = 0.0;
            for j in 0..cy {
                let j1 = if j + 1 == n[1] { 0 } else { j + 1 };
                for i in 0..cx {
                    let i1 = if i + 1 == n[0] { 0 } else { i + 1 };
                    let at = |x: usize, y: usize, z: usize| c[x + n[0] * (y + n[1] * z)];
                    let v = [
                        at(i, j, k),
                        at(i1, j, k),
                        at(i, j1, k),
                        at(i1, j1, k),
                        at(i, j, k1),
                        at(i1, j, k1),
                        at(i, j1, k1),
                        at(i1, j1, k1),
                    ];
                    sum += cell_area(&v, level);
                }
            }
            sum
        })
        .collect();
    slabs.iter().sum::<f64>() * spacing * spacing
}

/// The isosurface as a triangle mesh: `vertices` in the scene's coordinates (particle
/// `(i, j, k)` at `((i + ½)·spacing, ..)`) and `triangles` as indices into them, each oriented
/// so that its normal `(v1 − v0) × (v2 − v0)` points out of the region `c >= level`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IsoMesh {
    pub vertices: Vec<[f64; 3]>,
    /// Per vertex, the unit normal `−∇c / |∇c|` (∇c by central differences at the edge's two
    /// particles, interpolated to the crossing; zero where ∇c vanishes). For shading: the
    /// facets' own normals are noisy, as the tetrahedra leave thin triangles near particles whose
    /// c is close to the level.
    pub normals: Vec<[f64; 3]>,
    pub triangles: Vec<[usize; 3]>,
}

impl IsoMesh {
    /// The triangles' total area: [`isosurface_area`] of the same field up to rounding (the
    /// quadrilaterals are measured there by their diagonals, here as two triangles). What a
    /// reader of the written mesh can check against the `interface` column.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| self.vertices[k]);
                0.5 * norm(cross_product(sub(b, a), sub(c, a)))
            })
            .sum()
    }
}

/// The surface [`isosurface_area`] measures, as a mesh for pictures (`sphch figures` writes it
/// as VTK PolyData): the same cells, tetrahedra and crossings, each quadrilateral split into two
/// triangles along a diagonal, so the triangles' areas sum to [`isosurface_area`] up to rounding.
///
/// A crossing is computed once per lattice edge (from its lower end, so every tetrahedron sharing
/// the edge uses the same vertex) and shared: the mesh of a surface inside the box is closed,
/// every edge in exactly two triangles.
///
/// **Periodic seams.** The cells across a periodic axis's seam (from the last particle layer to
/// the first) are emitted *unwrapped*, between the last layer and its image one period on, so
/// their triangles are drawn in place just past the box edge (up to half a spacing beyond it) and
/// never stretched across the box. Their vertices on the image layer are not those of the first
/// layer (they sit a period apart), so a surface crossing the seam is one closed surface of the
/// periodic box but an open mesh, cut along the first layer and its image.
///
/// Built in two parallel passes over z-layers (the crossings owned by each layer, then the
/// triangles of each slab of cells) and joined in layer order, so the mesh is the same for every
/// thread count.
pub fn isosurface_mesh(
    c: &[f64],
    n: [usize; 3],
    spacing: f64,
    periodic: [bool; 3],
    level: f64,
) -> IsoMesh {
    assert_eq!(c.len(), n[0] * n[1] * n[2], "field length must be nx*ny*nz");
    // The unwrapped lattice of cell corners: a periodic axis has its n particles and the
    // first one's image, a free axis its n particles.
    let m = [0, 1, 2].map(|a| {
        if n[a] == 0 {
            0
        } else if periodic[a] {
            n[a] + 1
        } else {
            n[a]
        }
    });
    if m.iter().any(|&k| k < 2) {
        return IsoMesh::default();
    }
    let value = |p: [usize; 3]| {
        let w = [0, 1, 2].map(|a| if p[a] == n[a] { 0 } else { p[a] });
        c[w[0] + n[0] * (w[1] + n[1] * w[2])]
    };
    let per_layer = m[0] * m[1] * 7;
    assert!(
        per_layer < NONE as usize,
        "a z-layer of {m:?} has too many edges to index"
    );
    // Pass 1: per corner layer k, the crossings on the edges whose lower end lies in it, in the
    // order (site, direction), and for every such edge its index in that list (NONE if the edge
    // is not crossed). Direction d (1..=7) is the edge's step as corner bits (+x, +y, +z).
    // The gradient of c at a corner (central differences, one-sided at a free axis's ends), in
    // units of c per spacing: only its direction is used.
    let gradient = |p: [usize; 3]| {
        let w = [0, 1, 2].map(|a| if p[a] == n[a] { 0 } else { p[a] });
        let at = |x: [usize; 3]| c[x[0] + n[0] * (x[1] + n[1] * x[2])];
        let mut g = [0.0; 3];
        for a in 0..3 {
            let (lo, hi) = if periodic[a] {
                ((w[a] + n[a] - 1) % n[a], (w[a] + 1) % n[a])
            } else {
                (w[a].saturating_sub(1), (w[a] + 1).min(n[a] - 1))
            };
            let (mut l, mut h) = (w, w);
            l[a] = lo;
            h[a] = hi;
            let span = if periodic[a] { 2.0 } else { (hi - lo) as f64 };
            if span > 0.0 {
                g[a] = (at(h) - at(l)) / span;
            }
        }
        g
    };
    type Layer = (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<u32>);
    let layers: Vec<Layer> = (0..m[2])
        .into_par_iter()
        .map(|k| {
            let mut verts = Vec::new();
            let mut normals = Vec::new();
            let mut index = vec![NONE; per_layer];
            for j in 0..m[1] {
                for i in 0..m[0] {
                    let p = [i, j, k];
                    let vp = value(p);
                    for d in 1..8 {
                        let q = [i + (d & 1), j + ((d >> 1) & 1), k + ((d >> 2) & 1)];
                        if q[0] >= m[0] || q[1] >= m[1] || q[2] >= m[2] {
                            continue;
                        }
                        let vq = value(q);
                        if (vp >= level) == (vq >= level) {
                            continue;
                        }
                        let s = (level - vp) / (vq - vp);
                        let at =
                            |a: usize| (p[a] as f64 + 0.5 + s * (q[a] - p[a]) as f64) * spacing;
                        index[(i + m[0] * j) * 7 + d - 1] = verts.len() as u32;
                        verts.push([at(0), at(1), at(2)]);
                        // −∇c interpolated along the edge as c is: out of `c >= level`.
                        let (gp, gq) = (gradient(p), gradient(q));
                        let g = [0, 1, 2].map(|a| -(gp[a] + s * (gq[a] - gp[a])));
                        let len = norm(g);
                        normals.push(if len > 0.0 { g.map(|x| x / len) } else { g });
                    }
                }
            }
            (verts, normals, index)
        })
        .collect();
    let mut offset = Vec::with_capacity(layers.len());
    let total = layers.iter().map(|l| l.0.len()).sum();
    let mut vertices = Vec::with_capacity(total);
    let mut normals = Vec::with_capacity(total);
    for (v, g, _) in &layers {
        offset.push(vertices.len());
        vertices.extend_from_slice(v);
        normals.extend_from_slice(g);
    }
    // The vertex on the edge between corners a ⊂ b (as bits) of the cell at (i, j, k).
    let vertex = |i: usize, j: usize, k: usize, a: usize, b: usize| -> usize {
        let (x, y, z) = (i + (a & 1), j + ((a >> 1) & 1), k + ((a >> 2) & 1));
        let local = layers[z].2[(x + m[0] * y) * 7 + (a ^ b) - 1];
        debug_assert!(local != NONE, "a crossed edge without its vertex");
        offset[z] + local as usize
    };
    // Pass 2: per slab of cells, the triangles of its tetrahedra.
    let slabs: Vec<Vec<[usize; 3]>> = (0..m[2] - 1)
        .into_par_iter()
        .map(|k| {
            let mut tris = Vec::new();
            for j in 0..m[1] - 1 {
                for i in 0..m[0] - 1 {
                    let v = [0, 1, 2, 3, 4, 5, 6, 7]
                        .map(|b| value([i + (b & 1), j + ((b >> 1) & 1), k + ((b >> 2) & 1)]));
                    let first = v[0] >= level;
                    if v.iter().all(|&x| (x >= level) == first) {
                        continue;
                    }
                    for t in &TETRAHEDRA {
                        // Corners of a tetrahedron are a chain of bit sets: t[p] ⊂ t[q] for p < q.
                        let e = |p: usize, q: usize| {
                            let (lo, hi) = if p < q { (p, q) } else { (q, p) };
                            vertex(i, j, k, t[lo], t[hi])
                        };
                        let inside = t.map(|b| v[b] >= level);
                        let (Some(a_in), Some(a_out)) = (
                            inside.iter().position(|&x| x),
                            inside.iter().position(|&x| !x),
                        ) else {
                            continue;
                        };
                        // The outward normal points from an inside corner to an outside one.
                        let out = sub(corner(t[a_out]), corner(t[a_in]));
                        let mut push = |tri: [usize; 3]| {
                            let [a, b, c] = tri.map(|x| vertices[x]);
                            if dot(cross_product(sub(b, a), sub(c, a)), out) < 0.0 {
                                tris.push([tri[0], tri[2], tri[1]]);
                            } else {
                                tris.push(tri);
                            }
                        };
                        match cut(inside) {
                            Cut::Triangle { lone, others } => push(others.map(|q| e(lone, q))),
                            Cut::Quad {
                                inside: [a, b],
                                outside: [c, d],
                            } => {
                                // Split along the diagonal ac–bd.
                                let (ac, ad, bd, bc) = (e(a, c), e(a, d), e(b, d), e(b, c));
                                push([ac, ad, bd]);
                                push([ac, bd, bc]);
                            }
                            Cut::None => {}
                        }
                    }
                }
            }
            tris
        })
        .collect();
    let triangles = slabs.concat();
    IsoMesh {
        vertices,
        normals,
        triangles,
    }
}

/// No crossing on this edge (pass 1 of [`isosurface_mesh`]).
const NONE: u32 = u32::MAX;

/// Isosurface area inside one unit cell with corner values `v` (corner `b` at
/// `(b & 1, (b >> 1) & 1, (b >> 2) & 1)`).
fn cell_area(v: &[f64; 8], level: f64) -> f64 {
    let first = v[0] >= level;
    if v.iter().all(|&x| (x >= level) == first) {
        return 0.0;
    }
    TETRAHEDRA.iter().map(|t| tet_area(v, t, level)).sum()
}

/// The corner of the unit cell numbered `b`.
fn corner(b: usize) -> [f64; 3] {
    [(b & 1) as f64, ((b >> 1) & 1) as f64, ((b >> 2) & 1) as f64]
}

/// How the isosurface cuts a tetrahedron, in its local corner numbers 0..4 (positions in `t`).
enum Cut {
    /// All four corners on one side.
    None,
    /// `lone` alone on its side: a triangle across the edges from it to `others`, in order.
    Triangle { lone: usize, others: [usize; 3] },
    /// Inside `[a, b]`, outside `[c, d]`: the crossings on ac, ad, bd, bc form a planar
    /// quadrilateral in that cyclic order.
    Quad {
        inside: [usize; 2],
        outside: [usize; 2],
    },
}

/// The cut of a tetrahedron whose corners are `inside` (c >= level) or not. One case split for
/// the area and the mesh, so that both see the same pieces.
fn cut(inside: [bool; 4]) -> Cut {
    let n_in = inside.iter().filter(|&&x| x).count();
    match n_in {
        1 | 3 => {
            let lone = (0..4).find(|&k| inside[k] == (n_in == 1)).unwrap_or(0);
            let mut others = [0usize; 3];
            let mut m = 0;
            for k in 0..4 {
                if k != lone {
                    others[m] = k;
                    m += 1;
                }
            }
            Cut::Triangle { lone, others }
        }
        2 => {
            let mut ins = [0usize; 2];
            let mut outs = [0usize; 2];
            let (mut i, mut o) = (0, 0);
            for (k, &is_in) in inside.iter().enumerate() {
                if is_in {
                    ins[i] = k;
                    i += 1;
                } else {
                    outs[o] = k;
                    o += 1;
                }
            }
            Cut::Quad {
                inside: ins,
                outside: outs,
            }
        }
        _ => Cut::None,
    }
}

/// Area of the linear interpolant's isosurface in the tetrahedron `t` of the cell `v`.
fn tet_area(v: &[f64; 8], t: &[usize; 4], level: f64) -> f64 {
    // The crossing on the edge from corner a to corner b (one inside, one not, so v differ).
    let cross = |a: usize, b: usize| -> [f64; 3] {
        let s = (level - v[a]) / (v[b] - v[a]);
        let (p, q) = (corner(a), corner(b));
        [
            p[0] + s * (q[0] - p[0]),
            p[1] + s * (q[1] - p[1]),
            p[2] + s * (q[2] - p[2]),
        ]
    };
    match cut(t.map(|b| v[b] >= level)) {
        Cut::Triangle { lone, others } => {
            let q = others.map(|k| cross(t[lone], t[k]));
            0.5 * norm(cross_product(sub(q[1], q[0]), sub(q[2], q[0])))
        }
        Cut::Quad { inside, outside } => {
            // The quadrilateral's area is half its diagonals' cross product.
            let [a, b] = inside.map(|k| t[k]);
            let [c, d] = outside.map(|k| t[k]);
            let d1 = sub(cross(a, c), cross(b, d));
            let d2 = sub(cross(a, d), cross(b, c));
            0.5 * norm(cross_product(d1, d2))
        }
        Cut::None => 0.0,
    }
}

fn sub(p: [f64; 3], q: [f64; 3]) -> [f64; 3] {
    [p[0] - q[0], p[1] - q[1], p[2] - q[2]]
}

fn cross_product(p: [f64; 3], q: [f64; 3]) -> [f64; 3] {
    [
        p[1] * q[2] - p[2] * q[1],
        p[2] * q[0] - p[0] * q[2],
        p[0] * q[1] - p[1] * q[0],
    ]
}

fn dot(p: [f64; 3], q: [f64; 3]) -> f64 {
    p[0] * q[0] + p[1] * q[1] + p[2] * q[2]
}

fn norm(p: [f64; 3]) -> f64 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// `f(x, y, z)` at the particle positions (i + ½, ...) of an `n` lattice.
    fn field(n: [usize; 3], f: impl Fn(f64, f64, f64) -> f64) -> Vec<f64> {
        let mut c = Vec::with_capacity(n[0] * n[1] * n[2]);
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    c.push(f(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5));
                }
            }
        }
        c
    }

    /// A diffuse ball of radius `r0` (c = 0.5 exactly on the sphere), minimum-image distance in
    /// a periodic cube of side `l`.
    fn ball(l: usize, centre: [f64; 3], r0: f64, width: f64) -> Vec<f64> {
        let lf = l as f64;
        field([l, l, l], |x, y, z| {
            let d =
                [x - centre[0], y - centre[1], z - centre[2]].map(|d| d - lf * (d / lf).round());
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            0.5 + 0.5 * ((r0 - r) / width).tanh()
        })
    }

    const ALL: [bool; 3] = [true, true, true];

    #[test]
    fn flat_layer_in_a_periodic_box_is_exact() {
        // A slab between z = 5.3 and z = 14.1: two planes of 12 × 9 each.
        let n = [12, 9, 20];
        let c = field(n, |_, _, z| {
            0.5 * (((z - 5.3) / 1.5).tanh() - ((z - 14.1) / 1.5).tanh())
        });
        let a = isosurface_area(&c, n, 1.0, ALL, 0.5);
        assert!((a - 2.0 * 12.0 * 9.0).abs() < 1e-9, "area {a}");
        // Along each axis in turn (catches an axis or stride mix-up).
        let c = field([20, 12, 9], |x, _, _| {
            0.5 * (((x - 5.3) / 1.5).tanh() - ((x - 14.1) / 1.5).tanh())
        });
        let a = isosurface_area(&c, [20, 12, 9], 1.0, ALL, 0.5);
        assert!((a - 2.0 * 12.0 * 9.0).abs() < 1e-9, "area {a}");
        let c = field([9, 20, 12], |_, y, _| {
            0.5 * (((y - 5.3) / 1.5).tanh() - ((y - 14.1) / 1.5).tanh())
        });
        let a = isosurface_area(&c, [9, 20, 12], 1.0, ALL, 0.5);
        assert!((a - 2.0 * 12.0 * 9.0).abs() < 1e-9, "area {a}");
        // Spacing 0.5: a quarter.
        let c = field(n, |_, _, z| {
            0.5 * (((z - 5.3) / 1.5).tanh() - ((z - 14.1) / 1.5).tanh())
        });
        let a = isosurface_area(&c, n, 0.5, ALL, 0.5);
        assert!((a - 0.25 * 2.0 * 12.0 * 9.0).abs() < 1e-9, "area {a}");
    }

    #[test]
    fn free_axes_stop_at_the_outer_particles() {
        // The same layer with x free: the planes run from x = 0.5 to 11.5 (11 cells), and with
        // z free as well nothing changes, as the layer is inside.
        let n = [12, 9, 20];
        let c = field(n, |_, _, z| {
            0.5 * (((z - 5.3) / 1.5).tanh() - ((z - 14.1) / 1.5).tanh())
        });
        let a = isosurface_area(&c, n, 1.0, [false, true, true], 0.5);
        assert!((a - 2.0 * 11.0 * 9.0).abs() < 1e-9, "area {a}");
        let a = isosurface_area(&c, n, 1.0, [false, false, false], 0.5);
        assert!((a - 2.0 * 11.0 * 8.0).abs() < 1e-9, "area {a}");
    }

    #[test]
    fn tilted_plane_is_exact() {
        // c = z + 0.3 x + 0.2 y: the plane z = 10.4 − 0.3 x − 0.2 y stays inside z ∈ [0.5, 19.5]
        // over the box, and its area over [0.5, 11.5] × [0.5, 8.5] is 11 · 8 · √(1 + 0.09 + 0.04).
        // Linear interpolation reproduces a linear field, so the tetrahedra give it exactly.
        let n = [12, 9, 20];
        let c = field(n, |x, y, z| z + 0.3 * x + 0.2 * y);
        let a = isosurface_area(&c, n, 1.0, [false, false, false], 10.4);
        let exact = 11.0 * 8.0 * 1.13f64.sqrt();
        assert!((a - exact).abs() < 1e-9, "area {a}, exact {exact}");
    }

    /// The relative area error of balls of radius r in boxes of 4r, the interface width fixed at
    /// 1.5 spacings (as a simulated one), centre off the lattice.
    fn sphere_error(r: f64) -> f64 {
        let l = (4.0 * r) as usize;
        let c = ball(
            l,
            [
                l as f64 / 2.0 + 0.31,
                l as f64 / 2.0 - 0.17,
                l as f64 / 2.0 + 0.43,
            ],
            r,
            1.5,
        );
        let a = isosurface_area(&c, [l, l, l], 1.0, ALL, 0.5);
        let exact = 4.0 * PI * r * r;
        (a - exact) / exact
    }

    #[test]
    fn spheres_converge_to_four_pi_r_squared() {
        let mut last = f64::INFINITY;
        for (r, tol) in [(4.0, 2e-2), (8.0, 6e-3), (16.0, 1.5e-3)] {
            let e = sphere_error(r);
            println!("sphere r = {r}: relative area error {e:e}");
            assert!(
                e.abs() < tol,
                "r = {r}: relative error {e}, tolerance {tol}"
            );
            // Second order: doubling r (spacing / radius halved) cuts the error at least 3×.
            assert!(e.abs() < last / 3.0, "r = {r}: {e} after {last}");
            last = e.abs();
        }
    }

    #[test]
    fn a_ball_across_the_seams_equals_one_inside() {
        let (l, r) = (24, 6.0);
        let mid = isosurface_area(
            &ball(l, [12.31, 11.83, 12.43], r, 1.5),
            [l; 3],
            1.0,
            ALL,
            0.5,
        );
        for centre in [
            [0.31, 11.83, 12.43],
            [12.31, 23.83, 12.43],
            [0.31, 23.83, 0.43],
        ] {
            let seam = isosurface_area(&ball(l, centre, r, 1.5), [l; 3], 1.0, ALL, 0.5);
            let rel = (seam - mid).abs() / mid;
            println!("ball at {centre:?}: {seam} against {mid}, rel diff {rel:e}");
            assert!(rel < 1e-12, "centre {centre:?}: {seam} against {mid}");
        }
        // Without the wrap along x the ball at x = 0.31 is cut in two, each half open at its
        // outer layer: a band of about 2πr · 1 spacing is missing.
        let cut = isosurface_area(
            &ball(l, [0.31, 11.83, 12.43], r, 1.5),
            [l; 3],
            1.0,
            [false, true, true],
            0.5,
        );
        let band = 2.0 * PI * r;
        assert!(
            cut < mid - 0.5 * band && cut > mid - 1.5 * band,
            "{cut} against {mid}"
        );
    }

    #[test]
    fn uniform_fields_and_degenerate_lattices_have_no_surface() {
        let c = vec![0.7; 6 * 5 * 4];
        for level in [0.5, 0.7, 0.9] {
            assert_eq!(isosurface_area(&c, [6, 5, 4], 1.0, ALL, level), 0.0);
            assert_eq!(isosurface_area(&c, [6, 5, 4], 1.0, [false; 3], level), 0.0);
        }
        assert_eq!(isosurface_area(&[], [0, 0, 0], 1.0, ALL, 0.5), 0.0);
        assert_eq!(
            isosurface_area(&[1.0], [1, 1, 1], 1.0, [false; 3], 0.5),
            0.0
        );
    }

    #[test]
    fn one_high_corner_cuts_off_the_interpolants_corner() {
        // A 2 × 2 × 2 block, c = 1 at the origin and 0 elsewhere: every tetrahedron holds the
        // origin, the crossings are the edges' midpoints, and each tetrahedron's triangle has
        // area ⅛ (its sides are ½ e_b and ½ (e_b + e_c)): ¾ in all.
        let mut c = vec![0.0; 8];
        c[0] = 1.0;
        let a = isosurface_area(&c, [2, 2, 2], 1.0, [false; 3], 0.5);
        assert!((a - 0.75).abs() < 1e-15, "area {a}");
        // The complement (every corner but one inside) is the same surface.
        let c: Vec<f64> = c.iter().map(|v| 1.0 - v).collect();
        let a = isosurface_area(&c, [2, 2, 2], 1.0, [false; 3], 0.5);
        assert!((a - 0.75).abs() < 1e-15, "area {a}");
    }

    /// How often each directed edge (u, v) of the triangles occurs.
    fn directed_edges(m: &IsoMesh) -> std::collections::HashMap<(usize, usize), usize> {
        let mut e = std::collections::HashMap::new();
        for t in &m.triangles {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                *e.entry((a, b)).or_insert(0) += 1;
            }
        }
        e
    }

    #[test]
    fn the_meshs_triangles_add_up_to_the_area() {
        let layer =
            |_: f64, _: f64, z: f64| 0.5 * (((z - 5.3) / 1.5).tanh() - ((z - 14.1) / 1.5).tanh());
        let n = [12, 9, 20];
        let c = field(n, layer);
        for (periodic, exact) in [(ALL, 2.0 * 12.0 * 9.0), ([false; 3], 2.0 * 11.0 * 8.0)] {
            let m = isosurface_mesh(&c, n, 0.5, periodic, 0.5);
            let a = m.area();
            assert!((a - 0.25 * exact).abs() < 1e-9, "layer {periodic:?}: {a}");
        }
        let c = field(n, |x, y, z| z + 0.3 * x + 0.2 * y);
        let m = isosurface_mesh(&c, n, 1.0, [false; 3], 10.4);
        let exact = 11.0 * 8.0 * 1.13f64.sqrt();
        let a = m.area();
        assert!((a - exact).abs() < 1e-9, "tilted plane {a}, exact {exact}");
        // Differences are exact on a linear field: every normal is −(0.3, 0.2, 1)/√1.13.
        let want = [-0.3, -0.2, -1.0].map(|x| x / 1.13f64.sqrt());
        assert_eq!(m.normals.len(), m.vertices.len());
        for g in &m.normals {
            assert!(
                (0..3).all(|a| (g[a] - want[a]).abs() < 1e-12),
                "normal {g:?}"
            );
        }
        for (l, centre, r) in [
            (16, [8.31, 7.83, 8.43], 4.0),
            (32, [16.31, 15.83, 16.43], 8.0),
            (24, [0.31, 23.83, 0.43], 6.0),
        ] {
            let c = ball(l, centre, r, 1.5);
            let m = isosurface_mesh(&c, [l; 3], 1.0, ALL, 0.5);
            let (a, want) = (m.area(), isosurface_area(&c, [l; 3], 1.0, ALL, 0.5));
            let rel = (a - want).abs() / want;
            println!(
                "ball r = {r} at {centre:?}: mesh {a}, area {want}, rel diff {rel:e}, {} triangles",
                m.triangles.len()
            );
            assert!(rel < 1e-9, "ball r = {r}: mesh {a} against {want}");
            // Within 2 % of the sphere's 4πr² (the area's own tests bound the discretisation).
            assert!(
                (a / (4.0 * PI * r * r) - 1.0).abs() < 2e-2,
                "ball r = {r}: {a}"
            );
        }
    }

    #[test]
    fn a_ball_inside_a_periodic_box_is_a_closed_outward_sphere() {
        let (l, r) = (24, 6.0);
        let c = ball(l, [12.31, 11.83, 12.43], r, 1.5);
        let m = isosurface_mesh(&c, [l; 3], 1.0, ALL, 0.5);
        let e = directed_edges(&m);
        // Closed and consistently oriented: each directed edge once, and its reverse once, so
        // every undirected edge is in exactly two triangles.
        for (&(a, b), &k) in &e {
            assert_eq!(k, 1, "edge ({a}, {b}) in {k} triangles the same way round");
            assert_eq!(e.get(&(b, a)), Some(&1), "edge ({a}, {b}) has no twin");
        }
        // Every vertex is used, and the surface is a sphere: V − E + F = 2.
        let mut used = vec![false; m.vertices.len()];
        m.triangles.iter().flatten().for_each(|&k| used[k] = true);
        assert!(used.iter().all(|&u| u), "unused vertices");
        let (v, edges, f) = (m.vertices.len(), e.len() / 2, m.triangles.len());
        assert_eq!(
            v as i64 - edges as i64 + f as i64,
            2,
            "V {v}, E {edges}, F {f}"
        );
        // Outward: the divergence theorem's volume Σ a·(b × c)/6 is the ball's, positive.
        let vol: f64 = m
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|k| m.vertices[k]);
                (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0]))
                    / 6.0
            })
            .sum();
        let exact = 4.0 / 3.0 * PI * r * r * r;
        println!("ball: V {v}, E {edges}, F {f}, volume {vol} against {exact}");
        assert!(
            (vol / exact - 1.0).abs() < 2e-2,
            "volume {vol} against {exact}"
        );
        // Every vertex within a spacing of the sphere (the particles sit at i + ½), its normal a
        // unit vector close to the radial direction.
        let mut worst = 1.0f64;
        for (p, g) in m.vertices.iter().zip(&m.normals) {
            let x = [p[0] - 12.31, p[1] - 11.83, p[2] - 12.43];
            let d = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            assert!((d - r).abs() < 1.0, "vertex {p:?} at distance {d}");
            assert!((norm(*g) - 1.0).abs() < 1e-12, "normal {g:?}");
            worst = worst.min(dot(*g, x) / d);
        }
        println!("ball: smallest cosine between a vertex normal and the radius {worst}");
        assert!(
            worst > 0.99,
            "a normal {:.1}° off the radius",
            worst.acos().to_degrees()
        );
        // The same mesh for one worker and two.
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let m1 = one.install(|| isosurface_mesh(&c, [l; 3], 1.0, ALL, 0.5));
        let m2 = two.install(|| isosurface_mesh(&c, [l; 3], 1.0, ALL, 0.5));
        assert!(m1 == m && m2 == m, "the mesh depends on the thread count");
    }

    #[test]
    fn across_a_seam_the_mesh_is_drawn_unwrapped_past_the_box_edge() {
        // The ball at x = 0.31 reaches over the seam at x = 0: the cells between the last layer
        // (x = 23.5) and the first one's image (x = 24.5) are drawn there, not across the box.
        let (l, r) = (24, 6.0);
        let c = ball(l, [0.31, 11.83, 12.43], r, 1.5);
        let m = isosurface_mesh(&c, [l; 3], 1.0, ALL, 0.5);
        let xs = m.vertices.iter().map(|p| p[0]);
        let (lo, hi) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
        assert!(lo >= 0.5 && hi <= 24.5 && hi > 24.0, "x from {lo} to {hi}");
        // No triangle spans more than a cell's diagonal.
        for t in &m.triangles {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                let (p, q) = (m.vertices[a], m.vertices[b]);
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                assert!(d <= 3f64.sqrt() + 1e-12, "edge {p:?}–{q:?}");
            }
        }
        // Open only along the cut: the edges in one triangle lie on the first layer x = 0.5 or
        // its image x = 24.5, and the two rims are the same curve a period apart.
        let e = directed_edges(&m);
        let mut rims = [Vec::new(), Vec::new()];
        for &(a, b) in e.keys() {
            if !e.contains_key(&(b, a)) {
                let (p, q) = (m.vertices[a], m.vertices[b]);
                let side = if p[0] == 0.5 && q[0] == 0.5 {
                    0
                } else if p[0] == 24.5 && q[0] == 24.5 {
                    1
                } else {
                    panic!("open edge {p:?}–{q:?} off the cut");
                };
                rims[side].push([p[1], p[2]]);
            }
        }
        for rim in &mut rims {
            rim.sort_by(|a, b| a.partial_cmp(b).unwrap());
        }
        assert!(rims[0].len() > 20, "{} rim edges", rims[0].len());
        assert_eq!(rims[0].len(), rims[1].len());
        for (a, b) in rims[0].iter().zip(&rims[1]) {
            assert!(
                (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12,
                "{a:?} {b:?}"
            );
        }
    }

    #[test]
    fn no_surface_no_mesh() {
        let c = vec![0.7; 6 * 5 * 4];
        assert_eq!(
            isosurface_mesh(&c, [6, 5, 4], 1.0, ALL, 0.5),
            IsoMesh::default()
        );
        assert_eq!(
            isosurface_mesh(&[], [0, 0, 0], 1.0, ALL, 0.5),
            IsoMesh::default()
        );
        assert_eq!(
            isosurface_mesh(&[1.0], [1, 1, 1], 1.0, [false; 3], 0.5),
            IsoMesh::default()
        );
        // One high corner of a 2 × 2 × 2 block: six triangles around it, area ¾.
        let mut c = vec![0.0; 8];
        c[0] = 1.0;
        let m = isosurface_mesh(&c, [2, 2, 2], 1.0, [false; 3], 0.5);
        assert_eq!((m.vertices.len(), m.triangles.len()), (7, 6));
        assert!((m.area() - 0.75).abs() < 1e-15);
    }
}
