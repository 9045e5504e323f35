//! Where the particles are at t = 0 and the volume each stands for: the box's lattice, rings
//! filling a disc or an annulus, either one perturbed, or a file's points.
//!
//! Densities are matched (ρ = 1), so a particle's mass is its volume at t = 0. That volume is
//! also the Shepard density's fixed point (ρ_i = Σ m_j W_ij / Σ V_j W_ij = 1 when V = m), which
//! is why a scene never recomputes it.

use crate::bad_input;
use crate::config::{Arrangement, Domain, Shape};
use crate::error::Result;
use crate::geometry::Lattice;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;
use std::path::Path;

/// The particles of a scene at t = 0.
pub struct ParticleSet {
    pub positions: Vec<[f64; 3]>,
    /// V_i, the volume (area in 2D) the particle stands for; also its mass.
    pub volume: Vec<f64>,
}

/// How close two points of a file may be, in spacings.
const DUPLICATE: f64 = 1e-6;

/// The particles `domain` asks for, in its box `lattice`.
pub fn place(domain: &Domain, lattice: &Lattice) -> Result<ParticleSet> {
    let v0 = lattice.particle_volume();
    let mut set = match (domain.arrangement, domain.radii()) {
        (Arrangement::File, _) => {
            let path = domain
                .path
                .as_deref()
                .expect("validated: a file has a path");
            let positions = read_positions(path, domain, lattice)?;
            let v = domain.region_volume() / positions.len() as f64;
            let volume = vec![v; positions.len()];
            return Ok(ParticleSet { positions, volume });
        }
        (_, Some((r0, r1))) => rings(domain.centre(), r0, r1, lattice.spacing),
        (_, None) => ParticleSet {
            positions: lattice.positions(),
            volume: vec![v0; lattice.len()],
        },
    };
    if domain.arrangement == Arrangement::Perturbed {
        let amplitude = domain.amplitude.expect("validated") * lattice.spacing;
        perturb(
            &mut set.positions,
            lattice,
            amplitude,
            domain.seed.unwrap_or(0),
        );
    }
    Ok(set)
}

/// Concentric rings between radii `r0` and `r1` about `centre`, each about `h` wide and its
/// particles about `h` apart, every other ring turned by half a step so that no spoke lines up.
/// Each particle stands for an equal share of its ring's area.
fn rings(centre: [f64; 3], r0: f64, r1: f64, h: f64) -> ParticleSet {
    let count = ((r1 - r0) / h).round().max(1.0) as usize;
    let width = (r1 - r0) / count as f64;
    let mut set = ParticleSet {
        positions: Vec::new(),
        volume: Vec::new(),
    };
    for k in 0..count {
        let (inner, outer) = (r0 + k as f64 * width, r0 + (k + 1) as f64 * width);
        let r = 0.5 * (inner + outer);
        let n = ((2.0 * PI * r / h).round() as usize).max(3);
        let v = PI * (outer * outer - inner * inner) / n as f64;
        let turn = if k % 2 == 1 { 0.5 } else { 0.0 };
        for m in 0..n {
            let theta = 2.0 * PI * (m as f64 + turn) / n as f64;
            set.positions.push([
                centre[0] + r * theta.cos(),
                centre[1] + r * theta.sin(),
                0.0,
            ]);
            set.volume.push(v);
        }
    }
    set
}

/// Displace every particle by a uniform draw in [−amplitude, amplitude] along each axis, in
/// index order, axis by axis; periodic axes wrap into the box.
fn perturb(positions: &mut [[f64; 3]], lattice: &Lattice, amplitude: f64, seed: u64) {
    if amplitude == 0.0 {
        return;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for x in positions.iter_mut() {
        for (a, xa) in x.iter_mut().enumerate().take(lattice.dim()) {
            *xa += rng.gen_range(-amplitude..=amplitude);
            if lattice.is_periodic(a) {
                *xa = xa.rem_euclid(lattice.box_length(a));
            }
        }
    }
}

/// The positions of a CSV with header `x,y` (3D: `x,y,z`) and any further columns, which are
/// ignored. Refused, naming the line: a missing column, a value that is not a finite number, a
/// point outside the box or the shape, a point within 1e-6 spacing of an earlier one.
fn read_positions(path: &Path, domain: &Domain, lattice: &Lattice) -> Result<Vec<[f64; 3]>> {
    let name = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad_input!("key `domain.path`: cannot read {name}: {e}"))?;
    let dim = lattice.dim();
    let axes = &["x", "y", "z"][..dim];
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = match lines.next() {
        Some((_, h)) => h.split(',').map(str::trim).collect(),
        None => {
            return Err(bad_input!(
                "{name}: empty file; expected a header line starting `{}`",
                axes.join(",")
            ))
        }
    };
    if header.len() < dim || header[..dim] != *axes {
        return Err(bad_input!(
            "{name}, line 1: header is `{}`; expected it to start `{}` (further columns are ignored)",
            header.join(","),
            axes.join(",")
        ));
    }
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut line_of: Vec<usize> = Vec::new();
    for (k, line) in lines {
        let no = k + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        if cols.len() < dim {
            return Err(bad_input!(
                "{name}, line {no}: {} columns; expected at least {dim} ({})",
                cols.len(),
                axes.join(",")
            ));
        }
        let mut x = [0.0; 3];
        for a in 0..dim {
            let v = cols[a]
                .parse::<f64>()
                .map_err(|_| bad_input!("{name}, line {no}: `{}` is not a number", cols[a]))?;
            if !v.is_finite() {
                return Err(bad_input!(
                    "{name}, line {no}: `{}` is not a finite number",
                    cols[a]
                ));
            }
            x[a] = v;
        }
        if let Some(why) = outside(&x, domain, lattice) {
            return Err(bad_input!("{name}, line {no}: {why}"));
        }
        positions.push(x);
        line_of.push(no);
    }
    if positions.is_empty() {
        return Err(bad_input!("{name}: no positions after the header"));
    }
    let locator = Locator::new(lattice, &positions);
    for (i, x) in positions.iter().enumerate() {
        let tol = DUPLICATE * lattice.spacing;
        if let Some(j) = locator.within(lattice, &positions, x, tol, |j| j < i) {
            return Err(bad_input!(
                "{name}, line {}: the point ({}) lies within {DUPLICATE} spacing of line {}'s",
                line_of[i],
                shown(x, dim),
                line_of[j]
            ));
        }
    }
    Ok(positions)
}

fn shown(x: &[f64; 3], dim: usize) -> String {
    let parts: Vec<String> = x[..dim].iter().map(f64::to_string).collect();
    parts.join(", ")
}

/// Why `x` lies outside the box or the shape, if it does.
fn outside(x: &[f64; 3], domain: &Domain, lattice: &Lattice) -> Option<String> {
    let dim = lattice.dim();
    for a in 0..dim {
        let l = lattice.box_length(a);
        if !(0.0..l).contains(&x[a]) {
            return Some(format!(
                "the point ({}) lies outside the box [0, {l}) along {}",
                shown(x, dim),
                ["x", "y", "z"][a]
            ));
        }
    }
    let (r0, r1) = domain.radii()?;
    let c = domain.centre();
    let r = ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2)).sqrt();
    let shape = if domain.shape == Shape::Disc {
        format!("the disc of radius {r1} about ({}, {})", c[0], c[1])
    } else {
        format!("the annulus {r0} ≤ r ≤ {r1} about ({}, {})", c[0], c[1])
    };
    (!(r0..=r1).contains(&r)).then(|| {
        format!(
            "the point ({}) lies outside {shape} (r = {r})",
            shown(x, dim)
        )
    })
}

/// Points sorted into cells one spacing wide, to find a point near a given one in O(1).
pub struct Locator {
    cells: [usize; 3],
    size: [f64; 3],
    start: Vec<usize>,
    sorted: Vec<u32>,
}

impl Locator {
    pub(crate) fn new(lattice: &Lattice, positions: &[[f64; 3]]) -> Locator {
        let mut cells = [1usize; 3];
        let mut size = [1.0; 3];
        for a in 0..lattice.dim() {
            cells[a] = lattice.counts[a].max(1);
            size[a] = lattice.box_length(a) / cells[a] as f64;
        }
        let mut locator = Locator {
            cells,
            size,
            start: vec![0; cells.iter().product::<usize>() + 1],
            sorted: vec![0; positions.len()],
        };
        let flat: Vec<usize> = positions
            .iter()
            .map(|x| locator.flat(locator.cell(x)))
            .collect();
        for &c in &flat {
            locator.start[c + 1] += 1;
        }
        for k in 1..locator.start.len() {
            locator.start[k] += locator.start[k - 1];
        }
        let mut fill = locator.start.clone();
        for (i, &c) in flat.iter().enumerate() {
            locator.sorted[fill[c]] = i as u32;
            fill[c] += 1;
        }
        locator
    }

    fn cell(&self, x: &[f64; 3]) -> [isize; 3] {
        let mut c = [0isize; 3];
        for a in 0..3 {
            c[a] = ((x[a] / self.size[a]).floor() as isize).clamp(0, self.cells[a] as isize - 1);
        }
        c
    }

    fn flat(&self, c: [isize; 3]) -> usize {
        let [nx, ny, _] = self.cells;
        c[0] as usize + nx * (c[1] as usize + ny * c[2] as usize)
    }

    /// The first point `j` (by `accept`) within `tol` (< one spacing) of `x`, minimum image.
    pub(crate) fn within(
        &self,
        lattice: &Lattice,
        positions: &[[f64; 3]],
        x: &[f64; 3],
        tol: f64,
        accept: impl Fn(usize) -> bool,
    ) -> Option<usize> {
        let c = self.cell(x);
        let span = |a: usize| if a < lattice.dim() { -1..=1 } else { 0..=0 };
        for dz in span(2) {
            for dy in span(1) {
                for dx in span(0) {
                    let mut n = [c[0] + dx, c[1] + dy, c[2] + dz];
                    let mut inside = true;
                    for (a, na) in n.iter_mut().enumerate() {
                        let m = self.cells[a] as isize;
                        if a < lattice.dim() && lattice.is_periodic(a) {
                            *na = na.rem_euclid(m);
                        } else if !(0..m).contains(na) {
                            inside = false;
                        }
                    }
                    if !inside {
                        continue;
                    }
                    let k = self.flat(n);
                    for &j in &self.sorted[self.start[k]..self.start[k + 1]] {
                        let j = j as usize;
                        let d = lattice.displacement(x, &positions[j]);
                        if accept(j) && crate::operators::norm(&d) < tol {
                            return Some(j);
                        }
                    }
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Boundary;

    fn domain(text: &str) -> Domain {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn rings_fill_a_disc_with_its_area() {
        let d = domain(
            "particles = [40, 40]\nboundary = [\"free_surface\", \"free_surface\"]\nshape = \"disc\"\nradius = 15.0",
        );
        d.validate().unwrap();
        let set = place(&d, &d.lattice()).unwrap();
        let area: f64 = set.volume.iter().sum();
        assert!((area - PI * 225.0).abs() < 1e-9 * area, "area {area}");
        // About one particle per unit area, and none outside the disc.
        let n = set.positions.len() as f64;
        assert!((n / (PI * 225.0) - 1.0).abs() < 0.02, "{n} particles");
        for x in &set.positions {
            let r = ((x[0] - 20.0).powi(2) + (x[1] - 20.0).powi(2)).sqrt();
            assert!(r < 15.0);
        }
        // Nearest neighbours about one spacing apart, everywhere.
        let lat = d.lattice();
        let nl = crate::neighbors::search(&lat, &set.positions, 1.5);
        for i in 0..nl.len() {
            let nearest = nl
                .neighbors(i)
                .map(|p| crate::operators::norm(&nl.displacement[p]))
                .fold(f64::INFINITY, f64::min);
            assert!((0.7..1.3).contains(&nearest), "particle {i}: {nearest}");
        }
    }

    #[test]
    fn perturbed_lattice_wraps_and_keeps_its_volumes() {
        let d = domain(
            "particles = [20, 10]\nboundary = [\"periodic\", \"free_surface\"]\narrangement = \"perturbed\"\namplitude = 0.3\nseed = 4",
        );
        d.validate().unwrap();
        let lat = d.lattice();
        let set = place(&d, &lat).unwrap();
        let sites = lat.positions();
        let mut largest: f64 = 0.0;
        for (x, s) in set.positions.iter().zip(&sites) {
            let dx = lat.displacement(x, s);
            largest = largest.max(dx[0].abs()).max(dx[1].abs());
            assert!((0.0..20.0).contains(&x[0]) && (0.0..10.0).contains(&x[1]));
        }
        assert!(
            largest <= 0.3 && largest > 0.25,
            "largest displacement {largest}"
        );
        assert!(set.volume.iter().all(|&v| v == 1.0));
        assert_eq!(
            place(&d, &lat).unwrap().positions,
            set.positions,
            "a seed gives one set"
        );
    }

    #[test]
    fn a_positions_file_is_read_or_refused_naming_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.csv");
        let d = |text: &str| {
            std::fs::write(&path, text).unwrap();
            let mut d = domain(
                "particles = [4, 4]\nboundary = [\"periodic\", \"free_surface\"]\narrangement = \"file\"\npath = \"x\"",
            );
            d.path = Some(path.clone());
            place(&d, &d.lattice()).map(|s| s.positions)
        };
        let ok = d("x,y,c\n0.5,0.5,0.1\n1.5,0.5,0.2\n").unwrap();
        assert_eq!(ok, vec![[0.5, 0.5, 0.0], [1.5, 0.5, 0.0]]);
        let err = |text: &str| d(text).unwrap_err().to_string();
        assert!(err("x,y\n0.5,nan\n").contains("line 2: `nan` is not a finite number"));
        assert!(err("x,y\n0.5,0.5\n0.5\n").contains("line 3: 1 columns"));
        assert!(err("x,y\n0.5,4.5\n")
            .contains("line 2: the point (0.5, 4.5) lies outside the box [0, 4) along y"));
        assert!(err("x,y\n0.5,0.5\n1,1\n0.5,0.5000000000001\n").contains(
            "line 4: the point (0.5, 0.5000000000001) lies within 0.000001 spacing of line 2's"
        ));
        // Across the periodic axis too.
        assert!(err("x,y\n0.0,0.5\n3.9999999999,0.5\n").contains("of line 2's"));
        assert!(err("y,x\n0.5,0.5\n").contains("line 1: header is `y,x`"));
        assert!(err("x,y\n").contains("no positions"));
        let _ = Boundary::Periodic;
    }
}
