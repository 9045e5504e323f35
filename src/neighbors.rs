//! Neighbour search with a cell list: linear in the number of particles. Particles do not move in
//! this model, so the lists are built once per run.

use crate::geometry::Lattice;
use rayon::prelude::*;

/// For every particle, the other particles within `radius` and their displacement `x_i - x_j`
/// (minimum image across periodic axes), stored contiguously (CSR-like).
pub struct NeighborList {
    pub offsets: Vec<usize>,
    pub index: Vec<u32>,
    pub displacement: Vec<[f64; 3]>,
}

impl NeighborList {
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn neighbors(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }
}

/// Find all pairs closer than `radius` (the particle itself excluded).
///
/// Periodic axes must be longer than `2·radius` so a pair meets only through one image; the
/// scene checks that before calling.
pub(crate) fn search(lattice: &Lattice, positions: &[[f64; 3]], radius: f64) -> NeighborList {
    let dim = lattice.dim();
    let mut ncell = [1usize; 3];
    for (a, n) in ncell.iter_mut().enumerate().take(dim) {
        *n = ((lattice.box_length(a) / radius).floor() as usize).max(1);
    }
    let cell_size: Vec<f64> = (0..dim)
        .map(|a| lattice.box_length(a) / ncell[a] as f64)
        .collect();
    let cell_of = |x: &[f64; 3]| -> [usize; 3] {
        let mut c = [0usize; 3];
        for a in 0..dim {
            c[a] =
                ((x[a] / cell_size[a]).floor() as isize).clamp(0, ncell[a] as isize - 1) as usize;
        }
        c
    };
    let flat = |c: [usize; 3]| c[0] + ncell[0] * (c[1] + ncell[1] * c[2]);
    let total_cells = ncell[0] * ncell[1] * ncell[2];

    // Counting sort of particles into cells.
    let mut cell_start = vec![0usize; total_cells + 1];
    let cells: Vec<usize> = positions.iter().map(|x| flat(cell_of(x))).collect();
    for &c in &cells {
        cell_start[c + 1] += 1;
    }
    for k in 0..total_cells {
        cell_start[k + 1] += cell_start[k];
    }
    let mut fill = cell_start.clone();
    let mut sorted = vec![0u32; positions.len()];
    for (i, &c) in cells.iter().enumerate() {
        sorted[fill[c]] = i as u32;
        fill[c] += 1;
    }

    let r2 = radius * radius;
    let per_particle: Vec<Vec<(u32, [f64; 3])>> = positions
        .par_iter()
        .enumerate()
        .map(|(i, xi)| {
            let ci = cell_of(xi);
            // Neighbouring cells, each once even when an axis has fewer than three cells.
            let mut visit: Vec<usize> = Vec::with_capacity(27);
            let range = |a: usize| -> Vec<usize> {
                if a >= dim {
                    return vec![0];
                }
                let n = ncell[a] as isize;
                let mut v: Vec<usize> = (-1..=1)
                    .filter_map(|d| {
                        let c = ci[a] as isize + d;
                        if lattice.is_periodic(a) {
                            Some(c.rem_euclid(n) as usize)
                        } else if (0..n).contains(&c) {
                            Some(c as usize)
                        } else {
                            None
                        }
                    })
                    .collect();
                v.sort_unstable();
                v.dedup();
                v
            };
            let (rx, ry, rz) = (range(0), range(1), range(2));
            for &z in &rz {
                for &y in &ry {
                    for &x in &rx {
                        visit.push(flat([x, y, z]));
                    }
                }
            }
            let mut out = Vec::new();
            for c in visit {
                for &j in &sorted[cell_start[c]..cell_start[c + 1]] {
                    if j as usize == i {
                        continue;
                    }
                    let d = lattice.displacement(xi, &positions[j as usize]);
                    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    if d2 < r2 {
                        out.push((j, d));
                    }
                }
            }
            out.sort_unstable_by_key(|p| p.0);
            out
        })
        .collect();

    let mut offsets = Vec::with_capacity(positions.len() + 1);
    offsets.push(0);
    let total: usize = per_particle.iter().map(|v| v.len()).sum();
    let mut index = Vec::with_capacity(total);
    let mut displacement = Vec::with_capacity(total);
    for v in per_particle {
        for (j, d) in v {
            index.push(j);
            displacement.push(d);
        }
        offsets.push(index.len());
    }
    NeighborList {
        offsets,
        index,
        displacement,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Boundary;

    /// The O(N²) search the cell list must reproduce.
    fn brute_force(lat: &Lattice, pos: &[[f64; 3]], radius: f64) -> Vec<Vec<u32>> {
        (0..pos.len())
            .map(|i| {
                (0..pos.len() as u32)
                    .filter(|&j| {
                        let d = lat.displacement(&pos[i], &pos[j as usize]);
                        j as usize != i && d.iter().map(|v| v * v).sum::<f64>() < radius * radius
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn matches_brute_force_periodic_and_free() {
        for (counts, bnd) in [
            (vec![17, 13], vec![Boundary::Periodic, Boundary::Periodic]),
            (
                vec![17, 13],
                vec![Boundary::Periodic, Boundary::FreeSurface],
            ),
            (
                vec![9, 8],
                vec![Boundary::FreeSurface, Boundary::FreeSurface],
            ),
            (
                vec![7, 8, 9],
                vec![
                    Boundary::Periodic,
                    Boundary::FreeSurface,
                    Boundary::Periodic,
                ],
            ),
        ] {
            let lat = Lattice::new(counts, 1.0, bnd);
            let pos = lat.positions();
            let nl = search(&lat, &pos, 3.1);
            let bf = brute_force(&lat, &pos, 3.1);
            assert_eq!(bf.len(), pos.len());
            for (i, expected) in bf.iter().enumerate() {
                let got: Vec<u32> = nl.index[nl.neighbors(i)].to_vec();
                assert_eq!(&got, expected, "particle {i}");
            }
        }
    }

    #[test]
    fn neighbour_counts_of_the_two_kernel_readings() {
        let lat = Lattice::new(vec![40, 40], 1.0, vec![Boundary::Periodic; 2]);
        let pos = lat.positions();
        assert_eq!(search(&lat, &pos, 3.1).neighbors(0).len(), 28);
        assert_eq!(search(&lat, &pos, 9.3).neighbors(0).len(), 276);
    }
}
