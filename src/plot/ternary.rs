//! The ternary (triangle) phase diagram: polymer P at the top, solvent S bottom left,
//! non-solvent N bottom right, grid lines every 0.1 of each fraction, the binodal, the spinodal,
//! some tie-lines, the critical points and marked compositions.

use super::{ensure_font, write_png, Root, FONT};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// What the triangle shows; compositions are (φ_P, φ_N).
pub(crate) struct TernaryFigure<'a> {
    pub title: &'a str,
    /// Curves of the binodal, each a polyline.
    pub binodal: &'a [Vec<[f64; 2]>],
    /// Points on the spinodal (drawn as dots: no order assumed).
    pub spinodal: &'a [[f64; 2]],
    pub tie_lines: &'a [([f64; 2], [f64; 2])],
    /// Tie-lines that are sides of a three-phase triangle (drawn black).
    pub three_phase: &'a [([f64; 2], [f64; 2])],
    pub critical: &'a [[f64; 2]],
    /// Marked compositions and their labels.
    pub marks: &'a [([f64; 2], String)],
    /// A composition path over time (e.g. a film's mean composition), drawn as a line with a dot
    /// per point and its first and last points labelled; empty = none.
    pub path: &'a [[f64; 2]],
    /// The path's legend entry and the labels of its first and last points.
    pub path_labels: [&'a str; 3],
}

const SIZE: (u32, u32) = (900, 860);
/// Left and bottom of the triangle's base, and its side, in pixels.
const X0: f64 = 110.0;
const Y0: f64 = 730.0;
const SIDE: f64 = 680.0;

const BINODAL: RGBColor = RGBColor(31, 119, 180);
const SPINODAL: RGBColor = RGBColor(214, 39, 40);
const TIE: RGBColor = RGBColor(120, 120, 120);
const MARK: RGBColor = RGBColor(44, 160, 44);
const PATH: RGBColor = RGBColor(255, 127, 14);

/// Pixel of a composition (φ_P, φ_N).
pub(crate) fn pixel(phi: [f64; 2]) -> (i32, i32) {
    let (p, n) = (phi[0], phi[1]);
    let x = n + 0.5 * p;
    let y = p * 3f64.sqrt() / 2.0;
    (
        (X0 + SIDE * x).round() as i32,
        (Y0 - SIDE * y).round() as i32,
    )
}

fn text(
    root: &Root<'_>,
    s: &str,
    at: (i32, i32),
    size: u32,
    pos: Pos,
    color: RGBColor,
) -> Result<(), String> {
    let style = TextStyle::from((FONT, size).into_font())
        .color(&color)
        .pos(pos);
    root.draw(&Text::new(s.to_string(), at, style))
        .map_err(|e| e.to_string())
}

fn line(root: &Root<'_>, pts: Vec<(i32, i32)>, style: ShapeStyle) -> Result<(), String> {
    root.draw(&PathElement::new(pts, style))
        .map_err(|e| e.to_string())
}

/// Draw `fig` to `path` (PNG, written atomically).
pub(crate) fn ternary_png(path: &Path, fig: &TernaryFigure) -> Result<(), String> {
    ensure_font();
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    write_png(path, SIZE, |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let black = RGBColor(0, 0, 0);
        let grey = RGBColor(225, 225, 225);
        // Grid: constant φ_P (parallel to S–N), constant φ_N (parallel to S–P), constant φ_S.
        for k in 1..10 {
            let v = k as f64 / 10.0;
            let w = 1.0 - v;
            for (a, b) in [([v, 0.0], [v, w]), ([0.0, v], [w, v]), ([w, 0.0], [0.0, w])] {
                line(root, vec![pixel(a), pixel(b)], grey.stroke_width(1))?;
            }
            // Ticks where each fraction's grid lines meet an edge: φ_P on the left edge (S–P),
            // φ_S on the bottom (S–N), φ_N on the right (P–N).
            let label = format!("{v:.1}");
            let (x, y) = pixel([v, 0.0]);
            text(
                root,
                &label,
                (x - 8, y),
                15,
                Pos::new(HPos::Right, VPos::Center),
                black,
            )?;
            let (x, y) = pixel([0.0, w]);
            text(
                root,
                &label,
                (x, y + 10),
                15,
                Pos::new(HPos::Center, VPos::Top),
                black,
            )?;
            let (x, y) = pixel([w, v]);
            text(
                root,
                &label,
                (x + 8, y),
                15,
                Pos::new(HPos::Left, VPos::Center),
                black,
            )?;
        }
        let (s, n, p) = (pixel([0.0, 0.0]), pixel([0.0, 1.0]), pixel([1.0, 0.0]));
        line(root, vec![s, n, p, s], black.stroke_width(2))?;
        text(
            root,
            "P",
            (p.0, p.1 - 12),
            30,
            Pos::new(HPos::Center, VPos::Bottom),
            black,
        )?;
        text(
            root,
            "S",
            (s.0 - 14, s.1 + 14),
            30,
            Pos::new(HPos::Right, VPos::Top),
            black,
        )?;
        text(
            root,
            "N",
            (n.0 + 14, n.1 + 14),
            30,
            Pos::new(HPos::Left, VPos::Top),
            black,
        )?;
        let mid = |a: (i32, i32), b: (i32, i32)| ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
        let (lx, ly) = mid(s, p);
        text(
            root,
            "φ_P",
            (lx - 60, ly),
            18,
            Pos::new(HPos::Right, VPos::Center),
            black,
        )?;
        let (bx, by) = mid(s, n);
        text(
            root,
            "φ_S",
            (bx, by + 40),
            18,
            Pos::new(HPos::Center, VPos::Top),
            black,
        )?;
        let (rx, ry) = mid(n, p);
        text(
            root,
            "φ_N",
            (rx + 60, ry),
            18,
            Pos::new(HPos::Left, VPos::Center),
            black,
        )?;
        if !fig.title.is_empty() {
            text(
                root,
                fig.title,
                ((SIZE.0 / 2) as i32, 18),
                22,
                Pos::new(HPos::Center, VPos::Top),
                black,
            )?;
        }

        for (a, b) in fig.tie_lines.iter().filter(|(a, b)| finite(a) && finite(b)) {
            line(root, vec![pixel(*a), pixel(*b)], TIE.stroke_width(1))?;
        }
        for (a, b) in fig
            .three_phase
            .iter()
            .filter(|(a, b)| finite(a) && finite(b))
        {
            line(root, vec![pixel(*a), pixel(*b)], black.stroke_width(2))?;
        }
        for q in fig.spinodal.iter().filter(|q| finite(q)) {
            root.draw(&Circle::new(pixel(*q), 2, SPINODAL.filled()))
                .map_err(|e| e.to_string())?;
        }
        for curve in fig.binodal {
            let pts: Vec<(i32, i32)> = curve
                .iter()
                .filter(|q| finite(q))
                .map(|q| pixel(*q))
                .collect();
            line(root, pts, BINODAL.stroke_width(3))?;
        }
        for c in fig.critical.iter().filter(|q| finite(q)) {
            root.draw(&Circle::new(pixel(*c), 6, black.filled()))
                .map_err(|e| e.to_string())?;
        }
        for (q, label) in fig.marks.iter().filter(|(q, _)| finite(q)) {
            let (x, y) = pixel(*q);
            line(
                root,
                vec![(x - 8, y - 8), (x + 8, y + 8)],
                MARK.stroke_width(3),
            )?;
            line(
                root,
                vec![(x - 8, y + 8), (x + 8, y - 8)],
                MARK.stroke_width(3),
            )?;
            text(
                root,
                label,
                (x + 12, y - 4),
                16,
                Pos::new(HPos::Left, VPos::Bottom),
                MARK,
            )?;
        }

        let path: Vec<(i32, i32)> = fig
            .path
            .iter()
            .filter(|q| finite(q))
            .map(|q| pixel(*q))
            .collect();
        if !path.is_empty() {
            line(root, path.clone(), PATH.stroke_width(2))?;
            for &q in &path {
                root.draw(&Circle::new(q, 3, PATH.filled()))
                    .map_err(|e| e.to_string())?;
            }
            for (q, label) in [
                (path[0], fig.path_labels[1]),
                (path[path.len() - 1], fig.path_labels[2]),
            ] {
                text(
                    root,
                    label,
                    (q.0 - 10, q.1 + 4),
                    16,
                    Pos::new(HPos::Right, VPos::Top),
                    PATH,
                )?;
            }
        }

        // Legend, top left.
        let (lx, mut ly) = (40, 70);
        let entry = |root: &Root<'_>, y: i32, label: &str| {
            text(
                root,
                label,
                (lx + 40, y),
                16,
                Pos::new(HPos::Left, VPos::Center),
                black,
            )
        };
        line(root, vec![(lx, ly), (lx + 30, ly)], BINODAL.stroke_width(3))?;
        entry(root, ly, "binodal")?;
        ly += 24;
        for k in 0..4 {
            root.draw(&Circle::new((lx + 4 + 7 * k, ly), 2, SPINODAL.filled()))
                .map_err(|e| e.to_string())?;
        }
        entry(root, ly, "spinodal")?;
        ly += 24;
        line(root, vec![(lx, ly), (lx + 30, ly)], TIE.stroke_width(1))?;
        entry(root, ly, "tie-lines")?;
        if !fig.three_phase.is_empty() {
            ly += 24;
            line(root, vec![(lx, ly), (lx + 30, ly)], black.stroke_width(2))?;
            entry(root, ly, "side of a three-phase region")?;
        }
        if !fig.critical.is_empty() {
            ly += 24;
            root.draw(&Circle::new((lx + 15, ly), 6, black.filled()))
                .map_err(|e| e.to_string())?;
            entry(root, ly, "critical point")?;
        }
        if !fig.marks.is_empty() {
            ly += 24;
            line(
                root,
                vec![(lx + 8, ly - 8), (lx + 22, ly + 6)],
                MARK.stroke_width(3),
            )?;
            line(
                root,
                vec![(lx + 8, ly + 6), (lx + 22, ly - 8)],
                MARK.stroke_width(3),
            )?;
            entry(root, ly, "initial composition")?;
        }
        if !path.is_empty() {
            ly += 24;
            line(root, vec![(lx, ly), (lx + 30, ly)], PATH.stroke_width(2))?;
            root.draw(&Circle::new((lx + 15, ly), 3, PATH.filled()))
                .map_err(|e| e.to_string())?;
            entry(root, ly, fig.path_labels[0])?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{names, read_rgb};
    use super::*;

    #[test]
    fn draws_each_element_where_its_composition_is() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.png");
        let binodal = vec![vec![[0.1, 0.5], [0.3, 0.4], [0.5, 0.3]]];
        let spinodal = [[0.2, 0.2]];
        let marks = [([0.4, 0.1], "φ0".to_string())];
        ternary_png(
            &path,
            &TernaryFigure {
                title: "test",
                binodal: &binodal,
                spinodal: &spinodal,
                tie_lines: &[([0.05, 0.05], [0.05, 0.6])],
                three_phase: &[],
                critical: &[[0.6, 0.2]],
                marks: &marks,
                path: &[[0.7, 0.05], [0.7, 0.15], [0.75, 0.2]],
                path_labels: ["path", "start", "end"],
            },
        )
        .unwrap();
        assert_eq!(names(dir.path()), vec!["t.png"]);
        let (w, _, rgb) = read_rgb(&path);
        let at = |(x, y): (i32, i32)| {
            let i = 3 * (y as usize * w + x as usize);
            RGBColor(rgb[i], rgb[i + 1], rgb[i + 2])
        };
        assert_eq!(at(pixel([0.3, 0.4])), BINODAL);
        assert_eq!(at(pixel([0.2, 0.2])), SPINODAL);
        assert_eq!(at(pixel([0.4, 0.1])), MARK);
        assert_eq!(at(pixel([0.6, 0.2])), RGBColor(0, 0, 0));
        assert_eq!(at(pixel([0.05, 0.3])), TIE);
        assert_eq!(at(pixel([0.7, 0.1])), PATH, "the path's first segment");
        assert_eq!(at(pixel([0.75, 0.2])), PATH, "its last point");
        // The vertices: S at the bottom left, N bottom right, P on top.
        assert!(pixel([0.0, 0.0]).0 < pixel([0.0, 1.0]).0);
        assert!(pixel([1.0, 0.0]).1 < pixel([0.0, 0.0]).1);
    }
}
