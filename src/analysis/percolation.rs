//! Whether a phase connects the two faces of a film: percolation through face-connected lattice
//! sites (4-connected in 2D, 6-connected in 3D) along the last axis, the film's free axis.
//!
//! A membrane is useful when its pores run through it, and a bicontinuous pattern is one in
//! which both phases do; so the question asked of each phase is whether one connected cluster
//! of its sites touches both the bottom layer (index 0 of the last axis) and the top layer.
//! Sites count as connected across faces only (not edges or corners): two phases that touch
//! diagonally cannot both be connected through the same corner, and face connection is what a
//! flux through the lattice sees. The other axes wrap where they are periodic (a path may cross
//! x = 0); the last axis never does, as its two ends are the faces being joined.

/// Whether the `true` sites of `mask` (on a lattice of `counts`, axis 0 fastest, the last axis
/// the film's) join its first layer along the last axis to its last layer through face
/// neighbours, the other axes wrapping where `periodic` says. An empty lattice spans nothing; a
/// single layer spans wherever it has a `true` site.
pub fn spans(mask: &[bool], counts: &[usize], periodic: &[bool]) -> bool {
    assert_eq!(mask.len(), counts.iter().product::<usize>());
    assert_eq!(counts.len(), periodic.len());
    let dim = counts.len();
    if dim == 0 || mask.is_empty() {
        return false;
    }
    let mut strides = [1usize; 3];
    for a in 1..dim {
        strides[a] = strides[a - 1] * counts[a - 1];
    }
    let layer = strides[dim - 1];
    let top = mask.len() - layer;
    let mut seen = vec![false; mask.len()];
    let mut stack: Vec<usize> = (0..layer).filter(|&i| mask[i]).collect();
    for &i in &stack {
        seen[i] = true;
    }
    while let Some(i) = stack.pop() {
        if i >= top {
            return true;
        }
        for a in 0..dim {
            let (n, s) = (counts[a], strides[a]);
            let x = (i / s) % n;
            let wraps = periodic[a] && a + 1 < dim && n > 1;
            let down = if x > 0 {
                Some(i - s)
            } else if wraps {
                Some(i + (n - 1) * s)
            } else {
                None
            };
            let up = if x + 1 < n {
                Some(i + s)
            } else if wraps {
                Some(i - (n - 1) * s)
            } else {
                None
            };
            for j in [down, up].into_iter().flatten() {
                if mask[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    false
}

/// Which phases of `c` join the film's two faces: `[c >= level, c < level]`, the same split as
/// the isosurface's inside and outside.
pub fn phases_span(c: &[f64], counts: &[usize], periodic: &[bool], level: f64) -> [bool; 2] {
    let rich: Vec<bool> = c.iter().map(|&v| v >= level).collect();
    let lean: Vec<bool> = rich.iter().map(|&r| !r).collect();
    [
        spans(&rich, counts, periodic),
        spans(&lean, counts, periodic),
    ]
}

/// A film's extent and which of its phases join its two faces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilmSpan {
    /// The film's top layer along the last axis; `None` when no layer's mean reaches the
    /// surface level (no film).
    pub top: Option<usize>,
    /// `[c >= level, c < level]` each join layer 0 to the top layer inside the film.
    pub spans: [bool; 2],
}

/// The phases of `c` that join the faces of a film on the bottom wall: the film is layers
/// `0 ..= top` along the last axis, `top` the highest layer whose mean c reaches `surface_level`
/// (the 2D membrane's top surface, [`super::membrane::top_surface`], with a layer in place of a
/// row), or the whole lattice without a surface level (a film filling the box between its two
/// free faces).
pub fn film_spans(
    c: &[f64],
    counts: &[usize],
    periodic: &[bool],
    level: f64,
    surface_level: Option<f64>,
) -> FilmSpan {
    let dim = counts.len();
    let layer: usize = counts[..dim.saturating_sub(1)].iter().product();
    let layers = counts.last().copied().unwrap_or(0);
    let top = match surface_level {
        _ if layer == 0 || layers == 0 => None,
        Some(s) => super::membrane::top_surface(c, layer, s),
        None => Some(layers - 1),
    };
    let Some(top) = top else {
        return FilmSpan {
            top: None,
            spans: [false, false],
        };
    };
    let mut film = counts.to_vec();
    film[dim - 1] = top + 1;
    FilmSpan {
        top: Some(top),
        spans: phases_span(&c[..(top + 1) * layer], &film, periodic, level),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: [usize; 3] = [8, 7, 10];
    const FILM: [bool; 3] = [true, true, false];

    fn sites(n: [usize; 3], f: impl Fn(usize, usize, usize) -> bool) -> Vec<bool> {
        let mut m = Vec::with_capacity(n[0] * n[1] * n[2]);
        for z in 0..n[2] {
            for y in 0..n[1] {
                for x in 0..n[0] {
                    m.push(f(x, y, z));
                }
            }
        }
        m
    }

    #[test]
    fn a_straight_column_spans_and_a_closed_layer_blocks() {
        let column = sites(N, |x, y, _| x == 3 && y == 5);
        assert!(spans(&column, &N, &FILM));
        // The column with one site removed no longer does.
        let cut = sites(N, |x, y, z| x == 3 && y == 5 && z != 6);
        assert!(!spans(&cut, &N, &FILM));
        // Everything but one full layer: the phase is on both sides, yet does not span, and the
        // layer itself (the other phase) spans nothing either as it touches neither face.
        let blocked = sites(N, |_, _, z| z != 4);
        assert!(!spans(&blocked, &N, &FILM));
        let c: Vec<f64> = blocked.iter().map(|&b| if b { 0.0 } else { 1.0 }).collect();
        assert_eq!(phases_span(&c, &N, &FILM, 0.5), [false, false]);
        // A layer with one hole lets the phase through.
        let holed = sites(N, |x, y, z| z != 4 || (x == 0 && y == 0));
        assert!(spans(&holed, &N, &FILM));
        // A uniform field: the phase it is spans, the other does not exist.
        assert_eq!(
            phases_span(&vec![0.7; 8 * 7 * 10], &N, &FILM, 0.5),
            [true, false]
        );
    }

    #[test]
    fn paths_wrap_across_periodic_axes_only() {
        // Up at x = 0 to z = 5, across the x seam at z = 5, up at x = 7 from z = 5 to the top.
        let seam_x = sites(N, |x, y, z| {
            y == 2 && ((x == 0 && z <= 5) || (x == 7 && z >= 5))
        });
        assert!(spans(&seam_x, &N, &FILM));
        assert!(!spans(&seam_x, &N, &[false, true, false]));
        // The same across the y seam.
        let seam_y = sites(N, |x, y, z| {
            x == 2 && ((y == 0 && z <= 5) || (y == 6 && z >= 5))
        });
        assert!(spans(&seam_y, &N, &FILM));
        assert!(!spans(&seam_y, &N, &[true, false, false]));
        // The film axis never wraps: the two faces alone are not joined, periodic or not.
        let faces = sites(N, |_, _, z| z == 0 || z == 9);
        assert!(!spans(&faces, &N, &[true, true, true]));
    }

    #[test]
    fn diagonal_contact_does_not_connect() {
        // Two columns touching along an edge only (x, y offset by one each) at z = 4..5.
        let m = sites(N, |x, y, z| {
            (x == 2 && y == 2 && z <= 4) || (x == 3 && y == 3 && z >= 4)
        });
        assert!(!spans(&m, &N, &FILM));
        // A staircase through faces does.
        let m = sites(N, |x, y, z| {
            (x == 2 && y == 2 && z <= 4)
                || (x == 3 && y == 2 && z == 4)
                || (x == 3 && y == 3 && z >= 4)
        });
        assert!(spans(&m, &N, &FILM));
    }

    #[test]
    fn a_film_under_a_bath_is_cut_at_its_top_surface() {
        // Rich film (0.9) up to z = 5 with a lean channel (0.1) at (2, 3) through it, under a
        // lean bath (0.05): the lean phase joins the faces only through the channel, and the
        // rich phase (the whole film) always does.
        let film = |channel: bool| -> Vec<f64> {
            sites(N, |x, y, z| z <= 5 && !(channel && x == 2 && y == 3))
                .iter()
                .map(|&rich| if rich { 0.9 } else { 0.05 })
                .collect()
        };
        let surface = Some(0.5 * (0.9 + 0.05));
        let open = film_spans(&film(true), &N, &FILM, 0.5, surface);
        assert_eq!(
            open,
            FilmSpan {
                top: Some(5),
                spans: [true, true]
            }
        );
        let closed = film_spans(&film(false), &N, &FILM, 0.5, surface);
        assert_eq!(
            closed,
            FilmSpan {
                top: Some(5),
                spans: [true, false]
            }
        );
        // Without a surface level the film is the whole box, and the bath blocks the rich phase.
        let whole = film_spans(&film(true), &N, &FILM, 0.5, None);
        assert_eq!(
            whole,
            FilmSpan {
                top: Some(9),
                spans: [false, true]
            }
        );
        // No layer reaches the level: no film.
        let none = film_spans(&vec![0.05; 8 * 7 * 10], &N, &FILM, 0.5, surface);
        assert_eq!(
            none,
            FilmSpan {
                top: None,
                spans: [false, false]
            }
        );
    }

    #[test]
    fn two_dimensions_and_small_lattices() {
        // 2D: a winding 4-connected channel across x = 0 (rows of 5).
        let counts = [5, 4];
        #[rustfmt::skip]
        let m = [
            true,  false, false, false, false,
            true,  false, false, false, true,
            false, false, false, false, true,
            false, false, false, false, true,
        ];
        assert!(spans(&m, &counts, &[true, false]));
        assert!(!spans(&m, &counts, &[false, false]));
        assert!(!spans(&[], &[0, 0, 0], &FILM));
        assert!(
            spans(&[false, true], &[2, 1], &[true, false]),
            "one layer is both faces"
        );
        assert!(!spans(&[false, false], &[2, 1], &[true, false]));
    }
}
