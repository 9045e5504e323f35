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

/// Area of the linear interpolant's isosurface in the tetrahedron `t` of the cell `v`.
fn tet_area(v: &[f64; 8], t: &[usize; 4], level: f64) -> f64 {
    let inside = t.map(|b| v[b] >= level);
    let n_in = inside.iter().filter(|&&x| x).count();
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
    match n_in {
        1 | 3 => {
            // One corner on its own side: a triangle across its three edges.
            let lone = (0..4).find(|&k| inside[k] == (n_in == 1)).unwrap_or(0);
            let mut q = [[0.0; 3]; 3];
            let mut m = 0;
            for k in 0..4 {
                if k != lone {
                    q[m] = cross(t[lone], t[k]);
                    m += 1;
                }
            }
            0.5 * norm(cross_product(sub(q[1], q[0]), sub(q[2], q[0])))
        }
        2 => {
            // Inside {a, b}, outside {c, d}: the crossings on ac, ad, bd, bc form a planar
            // quadrilateral in that cyclic order; its area is half its diagonals' cross product.
            let mut ins = [0usize; 2];
            let mut outs = [0usize; 2];
            let (mut i, mut o) = (0, 0);
            for k in 0..4 {
                if inside[k] {
                    ins[i] = t[k];
                    i += 1;
                } else {
                    outs[o] = t[k];
                    o += 1;
                }
            }
            let [a, b] = ins;
            let [c, d] = outs;
            let d1 = sub(cross(a, c), cross(b, d));
            let d2 = sub(cross(a, d), cross(b, c));
            0.5 * norm(cross_product(d1, d2))
        }
        _ => 0.0,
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
}
