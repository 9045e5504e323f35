//! Where the particles are: a regular lattice in a box, with per-axis periodicity.
//! Everything is written for `dim` = 1, 2 or 3 (positions padded to three components).

/// Boundary treatment of one axis (`domain.boundary` in a scene).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Boundary {
    Periodic,
    FreeSurface,
}

/// A regular lattice: particle `(i0, i1, ..)` sits at `((i0 + ½)·L0, (i1 + ½)·L0, ..)` in `[0, n·L0)`.
#[derive(Clone, Debug)]
pub struct Lattice {
    pub counts: Vec<usize>,
    pub spacing: f64,
    pub boundary: Vec<Boundary>,
}

impl Lattice {
    pub fn new(counts: Vec<usize>, spacing: f64, boundary: Vec<Boundary>) -> Self {
        assert_eq!(counts.len(), boundary.len());
        assert!((1..=3).contains(&counts.len()));
        Lattice {
            counts,
            spacing,
            boundary,
        }
    }

    pub(crate) fn dim(&self) -> usize {
        self.counts.len()
    }

    pub fn len(&self) -> usize {
        self.counts.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Edge length of the box along `axis`.
    pub(crate) fn box_length(&self, axis: usize) -> f64 {
        self.counts[axis] as f64 * self.spacing
    }

    pub(crate) fn is_periodic(&self, axis: usize) -> bool {
        self.boundary[axis] == Boundary::Periodic
    }

    pub(crate) fn fully_periodic(&self) -> bool {
        self.boundary.iter().all(|b| *b == Boundary::Periodic)
    }

    /// Whether the scene builds its operator as layer stencils, without neighbour lists or a
    /// matrix: a 3D lattice periodic along x and y (a periodic box or a film). 2D lattices keep
    /// the assembled matrix, so their results stay bitwise what they were.
    pub(crate) fn has_layer_stencils(&self) -> bool {
        self.dim() == 3 && self.is_periodic(0) && self.is_periodic(1)
    }

    /// Volume (area in 2D) of one particle.
    pub(crate) fn particle_volume(&self) -> f64 {
        self.spacing.powi(self.dim() as i32)
    }

    /// Lattice multi-index of particle `i` (axis 0 fastest).
    pub(crate) fn multi_index(&self, mut i: usize) -> [usize; 3] {
        let mut m = [0; 3];
        for (a, n) in self.counts.iter().enumerate() {
            m[a] = i % n;
            i /= n;
        }
        m
    }

    pub fn position(&self, i: usize) -> [f64; 3] {
        let m = self.multi_index(i);
        let mut x = [0.0; 3];
        for a in 0..self.dim() {
            x[a] = (m[a] as f64 + 0.5) * self.spacing;
        }
        x
    }

    pub fn positions(&self) -> Vec<[f64; 3]> {
        (0..self.len()).map(|i| self.position(i)).collect()
    }

    /// `x_i - x_j` with the minimum-image convention on periodic axes.
    pub(crate) fn displacement(&self, xi: &[f64; 3], xj: &[f64; 3]) -> [f64; 3] {
        let mut d = [0.0; 3];
        for a in 0..self.dim() {
            let mut v = xi[a] - xj[a];
            if self.is_periodic(a) {
                let l = self.box_length(a);
                v -= l * (v / l).round();
            }
            d[a] = v;
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_and_minimum_image() {
        let lat = Lattice::new(
            vec![4, 3],
            2.0,
            vec![Boundary::Periodic, Boundary::FreeSurface],
        );
        assert_eq!(lat.len(), 12);
        assert_eq!(lat.position(0), [1.0, 1.0, 0.0]);
        assert_eq!(lat.position(5), [3.0, 3.0, 0.0]);
        let d = lat.displacement(&lat.position(0), &lat.position(3));
        assert_eq!(d[0], 2.0, "periodic x wraps: 1 - 7 + 8");
        let d = lat.displacement(&lat.position(0), &lat.position(8));
        assert_eq!(d[1], -4.0, "free-surface y does not wrap");
    }
}
