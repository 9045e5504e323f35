//! The structure of a membrane made by non-solvent induced phase separation, measured on the
//! lattice image of the polymer fraction φ_P of a film lying on the bottom wall (row 0) under a
//! bath (the rows above it).
//!
//! Definitions (docs/analysis.md, "The membrane of a ternary run", states the same):
//!
//! * A site is **polymer-rich** when φ_P > `rich_above`, otherwise **polymer-lean** (the pore
//!   phase). `sphch analyze` sets `rich_above` to the midpoint in φ_P of a tie-line.
//! * The film reaches up to the highest row whose mean φ_P over x is at least `surface_level`
//!   (midway between the film's and the bath's initial φ_P: where the polymer profile has
//!   fallen halfway to the bath; a droplet in the bath lifts it only if it fills a row that much). Its **top
//!   surface** is the highest row at or below that one which holds a polymer-rich site: the
//!   rows above it are the diffuse film–bath interface, lean by the threshold without being
//!   pores. A film with no polymer-rich site yet (before it separates) has its top surface at
//!   the first row. The film is the top-surface row and every row below it; the **depth** of a
//!   row is its distance below the top surface, (top − row) · spacing.
//! * The **skin** is the first run of consecutive rows, scanning down from the top surface,
//!   whose polymer-rich fraction is ≥ [`SKIN_FRACTION`]; it must begin within the top
//!   [`SURFACE_EDGE_ROWS`] rows of the film (a rough surface). Its thickness is rows · spacing;
//!   zero when no such run begins there.
//! * The **sublayer** is every film row below the skin (the whole film when there is no skin).
//!   Its **pores** are the 4-connected polymer-lean domains inside it (periodic in x when x is,
//!   never joined across the skin): their count, mean area (sites · spacing²) and the
//!   equivalent diameter 2√(A/π) of that mean area.
//! * The pore phase **percolates** when a 4-connected path of polymer-lean sites inside the film
//!   joins the top-surface row to the bottom row (periodic in x when x is). A dense skin blocks
//!   that by definition, so the **sublayer percolates** when such a path inside the sublayer joins
//!   its top row (the one under the skin) to the bottom row: an open support under the skin.

/// Least polymer-rich fraction of a skin row.
pub const SKIN_FRACTION: f64 = 0.9;
/// How many rows at the top of the film the skin may begin below the top surface (that row
/// included): the film–bath interface is a few spacings wide.
pub const SURFACE_EDGE_ROWS: usize = 3;

/// The lattice image: `nx × ny` sites, index `ix + nx·iy`, row 0 on the bottom wall.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    pub nx: usize,
    pub ny: usize,
    pub spacing: f64,
    /// Whether x wraps around (pores and paths may cross x = 0).
    pub periodic_x: bool,
}

/// The two levels in φ_P the measurements use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Levels {
    /// Polymer-rich: φ_P above this.
    pub rich_above: f64,
    /// The top surface: the highest row whose mean φ_P reaches this.
    pub surface_level: f64,
}

/// The polymer-lean domains of the sublayer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pores {
    pub count: usize,
    /// Mean area (spacing² units); NaN when there are none.
    pub mean_area: f64,
    /// 2√(mean_area/π); NaN when there are none.
    pub diameter: f64,
}

/// One snapshot's membrane.
#[derive(Clone, Debug, PartialEq)]
pub struct Membrane {
    /// The top-surface row; `None` when no row's mean φ_P reaches the surface level (no film).
    /// Without a polymer-rich site, the highest row whose mean reaches it.
    pub top_row: Option<usize>,
    /// Rows of the skin (0 = none) and the row of its top.
    pub skin_rows: usize,
    pub skin_top_row: Option<usize>,
    /// Polymer-lean fraction of each film row, from the top surface (depth 0) down to row 0.
    pub porosity: Vec<f64>,
    /// Polymer-lean fraction of the whole sublayer (NaN when it has no rows).
    pub sublayer_porosity: f64,
    pub pores: Pores,
    pub percolates: bool,
    pub sublayer_percolates: bool,
}

impl Membrane {
    /// y of the top-surface row's sites (NaN without a film).
    pub fn top_y(&self, grid: &Grid) -> f64 {
        self.top_row
            .map_or(f64::NAN, |r| (r as f64 + 0.5) * grid.spacing)
    }

    /// The film's thickness, rows · spacing (0 without a film).
    pub fn film_thickness(&self, grid: &Grid) -> f64 {
        self.top_row.map_or(0.0, |r| (r + 1) as f64 * grid.spacing)
    }

    pub fn skin_thickness(&self, grid: &Grid) -> f64 {
        self.skin_rows as f64 * grid.spacing
    }
}

/// Measure the membrane in `phi_p` (`grid.nx · grid.ny` values).
pub fn measure(phi_p: &[f64], grid: &Grid, levels: &Levels) -> Membrane {
    let nx = grid.nx;
    debug_assert_eq!(phi_p.len(), nx * grid.ny);
    let lean: Vec<bool> = phi_p.iter().map(|&v| !(v > levels.rich_above)).collect();
    let Some(extent) = top_surface(phi_p, nx, levels.surface_level) else {
        return Membrane {
            top_row: None,
            skin_rows: 0,
            skin_top_row: None,
            porosity: Vec::new(),
            sublayer_porosity: f64::NAN,
            pores: no_pores(),
            percolates: false,
            sublayer_percolates: false,
        };
    };
    let top = lean[..(extent + 1) * nx]
        .chunks_exact(nx)
        .rposition(|row| row.iter().any(|&l| !l))
        .unwrap_or(extent);
    let porosity: Vec<f64> = (0..=top)
        .rev()
        .map(|r| lean_fraction(&lean[r * nx..(r + 1) * nx]))
        .collect();
    let (skin_top_row, skin_rows) = match skin(&porosity) {
        Some((start, rows)) => (Some(top - start), rows),
        None => (None, 0),
    };
    // The sublayer: rows 0 .. (below the skin), or the whole film.
    let sub_rows = skin_top_row.map_or(top + 1, |s| s + 1 - skin_rows);
    let sublayer = &lean[..sub_rows * nx];
    let sublayer_porosity = if sub_rows == 0 {
        f64::NAN
    } else {
        lean_fraction(sublayer)
    };
    let sizes = domain_sizes(sublayer, nx, grid.periodic_x);
    let pores = if sizes.is_empty() {
        no_pores()
    } else {
        let area = grid.spacing * grid.spacing;
        let mean_area = sizes.iter().sum::<usize>() as f64 * area / sizes.len() as f64;
        Pores {
            count: sizes.len(),
            mean_area,
            diameter: 2.0 * (mean_area / std::f64::consts::PI).sqrt(),
        }
    };
    let percolates = percolates(&lean[..(top + 1) * nx], nx, grid.periodic_x);
    let sublayer_percolates = sub_rows > 0 && self::percolates(sublayer, nx, grid.periodic_x);
    Membrane {
        top_row: Some(top),
        skin_rows,
        skin_top_row,
        porosity,
        sublayer_porosity,
        pores,
        percolates,
        sublayer_percolates,
    }
}

fn no_pores() -> Pores {
    Pores {
        count: 0,
        mean_area: f64::NAN,
        diameter: f64::NAN,
    }
}

fn lean_fraction(sites: &[bool]) -> f64 {
    sites.iter().filter(|&&l| l).count() as f64 / sites.len() as f64
}

/// The highest row whose mean φ_P is at least `level` (the film's extent).
pub fn top_surface(phi_p: &[f64], nx: usize, level: f64) -> Option<usize> {
    phi_p
        .chunks_exact(nx)
        .rposition(|row| row.iter().sum::<f64>() / nx as f64 >= level)
}

/// The skin in a porosity profile (index = depth in rows): `(depth of its top, rows)` of the
/// first run of rows with rich fraction ≥ [`SKIN_FRACTION`], if it begins within
/// [`SURFACE_EDGE_ROWS`] of the surface.
pub fn skin(porosity: &[f64]) -> Option<(usize, usize)> {
    let dense = |p: f64| 1.0 - p >= SKIN_FRACTION - 1e-12;
    let start = porosity
        .iter()
        .take(SURFACE_EDGE_ROWS)
        .position(|&p| dense(p))?;
    let rows = porosity[start..].iter().take_while(|&&p| dense(p)).count();
    Some((start, rows))
}

/// The 4-neighbours of site `i` on `rows` rows of `nx` sites (x wrapping when `periodic_x`),
/// into `out`; returns how many.
fn neighbours(i: usize, nx: usize, rows: usize, periodic_x: bool, out: &mut [usize; 4]) -> usize {
    let (x, y) = (i % nx, i / nx);
    let mut k = 0;
    let mut push = |j: usize| {
        out[k] = j;
        k += 1;
    };
    if x > 0 {
        push(i - 1);
    } else if periodic_x && nx > 1 {
        push(i + nx - 1);
    }
    if x + 1 < nx {
        push(i + 1);
    } else if periodic_x && nx > 1 {
        push(i + 1 - nx);
    }
    if y > 0 {
        push(i - nx);
    }
    if y + 1 < rows {
        push(i + nx);
    }
    k
}

/// Sizes (in sites) of the 4-connected domains of `mask` (rows of `nx`), x wrapping when
/// `periodic_x`; in order of each domain's lowest site.
pub fn domain_sizes(mask: &[bool], nx: usize, periodic_x: bool) -> Vec<usize> {
    let rows = mask.len() / nx.max(1);
    let mut seen = vec![false; mask.len()];
    let mut stack = Vec::new();
    let mut sizes = Vec::new();
    let mut nb = [0usize; 4];
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut size = 0;
        while let Some(i) = stack.pop() {
            size += 1;
            let k = neighbours(i, nx, rows, periodic_x, &mut nb);
            for &j in &nb[..k] {
                if mask[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        sizes.push(size);
    }
    sizes
}

/// Whether a 4-connected path of `mask` sites joins the top row to row 0 (the film's axis is
/// the last one; [`super::percolation::spans`], which does the same in 3D).
pub fn percolates(mask: &[bool], nx: usize, periodic_x: bool) -> bool {
    if nx == 0 {
        return false;
    }
    super::percolation::spans(mask, &[nx, mask.len() / nx], &[periodic_x, false])
}

#[cfg(test)]
mod tests {
    use super::*;

    const RICH: f64 = 0.7;
    const LEAN: f64 = 0.01;
    const LEVELS: Levels = Levels {
        rich_above: 0.35,
        surface_level: 0.1,
    };

    fn grid(nx: usize, ny: usize) -> Grid {
        Grid {
            nx,
            ny,
            spacing: 1.0,
            periodic_x: true,
        }
    }

    /// A field of `ny` rows: rows below `film` rich, the rest bath (lean).
    fn film(nx: usize, ny: usize, film: usize) -> Vec<f64> {
        (0..nx * ny)
            .map(|i| if i / nx < film { RICH } else { LEAN })
            .collect()
    }

    fn set(phi: &mut [f64], nx: usize, x: usize, y: usize, v: f64) {
        phi[x + nx * y] = v;
    }

    /// A film of 20 rows on 32 columns with four lean squares of `side` (columns 1, 9, 17, 25 on,
    /// rows 1 on) and, with `column`, a lean column 4 wide (x = 4..=7, a row 0.875 rich) from row
    /// 1 + side up to the skin: the top k rows are a dense skin.
    fn skin_over_pores(k: usize, side: usize, column: bool) -> Vec<f64> {
        let (nx, ny) = (32, 40);
        let mut phi = film(nx, ny, 20);
        for y in 1..(1 + side) {
            for x0 in (0..nx).step_by(8) {
                for x in x0 + 1..x0 + 1 + side {
                    set(&mut phi, nx, x, y, LEAN);
                }
            }
        }
        // Porosity below the skin: a lean column up to row 20 − k − 1.
        for y in (1 + side)..(20 - k) {
            if !column {
                break;
            }
            for x in 4..8 {
                set(&mut phi, nx, x, y, LEAN);
            }
        }
        phi
    }

    #[test]
    fn a_skin_of_exactly_k_rows() {
        for k in [1, 3, 7] {
            let phi = skin_over_pores(k, 3, true);
            let m = measure(&phi, &grid(32, 40), &LEVELS);
            assert_eq!(m.top_row, Some(19), "k = {k}");
            assert_eq!(m.skin_rows, k, "k = {k}");
            assert_eq!(m.skin_top_row, Some(19));
            assert_eq!(m.skin_thickness(&grid(32, 40)), k as f64);
            assert_eq!(m.porosity.len(), 20);
            assert_eq!(m.porosity[..k], vec![0.0; k][..]);
            assert_eq!(m.porosity[k], 4.0 / 32.0, "the column below the skin");
            assert!(!m.percolates, "a dense skin blocks");
        }
    }

    #[test]
    fn a_skin_below_a_diffuse_edge_and_one_too_deep() {
        let (nx, ny) = (16, 30);
        let g = grid(nx, ny);
        let mut phi = film(nx, ny, 12);
        // Rows 11, 10: the interface's edge, mean above the surface level but lean everywhere:
        // not film.
        for y in 10..12 {
            for x in 0..nx {
                set(&mut phi, nx, x, y, 0.2);
            }
        }
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!(m.top_row, Some(9));
        assert_eq!((m.skin_top_row, m.skin_rows), (Some(9), 10));
        assert_eq!(m.porosity, vec![0.0; 10]);
        // Rows 11, 10, 9 half rich (a rough top): the skin would begin at depth 3, too deep.
        let mut phi = film(nx, ny, 12);
        for y in 9..12 {
            for x in 0..nx / 2 {
                set(&mut phi, nx, 2 * x, y, LEAN);
            }
        }
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!(m.top_row, Some(11));
        assert_eq!((m.skin_top_row, m.skin_rows), (None, 0));
        assert_eq!(m.porosity[..4], [0.5, 0.5, 0.5, 0.0]);
        // Two such rows: it begins at depth 2, within the edge.
        for x in 0..nx {
            set(&mut phi, nx, x, 9, RICH);
        }
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!((m.skin_top_row, m.skin_rows), (Some(9), 10));
        // A row with 2 of 16 sites lean (0.875 rich) is not skin, one with 1 of 16 is.
        let mut phi = film(nx, ny, 12);
        set(&mut phi, nx, 3, 11, LEAN);
        set(&mut phi, nx, 3, 8, LEAN);
        set(&mut phi, nx, 9, 8, LEAN);
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!((m.skin_top_row, m.skin_rows), (Some(11), 3));
        // A film not yet separated (all lean, mean above the surface level): all of it porous.
        let phi: Vec<f64> = (0..nx * ny)
            .map(|i| if i / nx < 12 { 0.2 } else { LEAN })
            .collect();
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!(m.top_row, Some(11));
        assert_eq!((m.skin_rows, m.porosity.clone()), (0, vec![1.0; 12]));
        assert!(m.percolates);
        assert_eq!((m.pores.count, m.pores.mean_area), (1, 12.0 * 16.0));
    }

    #[test]
    fn square_pores_of_known_area() {
        // Skin of 2 rows; 4 square pores of side 3 (area 9) in the sublayer.
        let g = grid(32, 40);
        let m = measure(&skin_over_pores(2, 3, false), &g, &LEVELS);
        // Without the column every row above the squares is dense: rows 19 down to 4.
        assert_eq!(m.skin_rows, 16);
        assert_eq!(m.pores.count, 4);
        assert_eq!(m.pores.mean_area, 9.0);
        assert!((m.pores.diameter - 2.0 * (9.0 / std::f64::consts::PI).sqrt()).abs() < 1e-12);
        assert!(!m.percolates);
        // With the column (x = 4..=7, y = 4..=17: 56 sites, apart from the squares): 5 pores.
        let phi = skin_over_pores(2, 3, true);
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!(m.skin_rows, 2);
        assert_eq!(m.pores.count, 5);
        let mean = (4.0 * 9.0 + 56.0) / 5.0;
        assert!((m.pores.mean_area - mean).abs() < 1e-12, "{:?}", m.pores);
        assert!((m.pores.diameter - 2.0 * (mean / std::f64::consts::PI).sqrt()).abs() < 1e-12);
        // Spacing 0.5: areas scale by 1/4.
        let g2 = Grid { spacing: 0.5, ..g };
        let m2 = measure(&phi, &g2, &LEVELS);
        assert!((m2.pores.mean_area - mean / 4.0).abs() < 1e-12);
        assert_eq!(m2.skin_thickness(&g2), 1.0);
        // Sublayer porosity: (36 + 56) lean sites of 18 rows × 32.
        assert!((m.sublayer_porosity - 92.0 / (18.0 * 32.0)).abs() < 1e-12);
    }

    #[test]
    fn a_pore_across_x_0_is_one_pore_when_x_wraps() {
        let (nx, ny) = (20, 30);
        let mut phi = film(nx, ny, 10);
        // A 4 × 2 pore split by x = 0: columns 18, 19, 0, 1 of rows 3, 4.
        for y in 3..5 {
            for x in [18, 19, 0, 1] {
                set(&mut phi, nx, x, y, LEAN);
            }
        }
        let g = grid(nx, ny);
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!(m.pores.count, 1);
        assert_eq!(m.pores.mean_area, 8.0);
        let walled = Grid {
            periodic_x: false,
            ..g
        };
        let m = measure(&phi, &walled, &LEVELS);
        assert_eq!(m.pores.count, 2);
        assert_eq!(m.pores.mean_area, 4.0);
    }

    #[test]
    fn a_channel_percolates_and_a_blocked_one_does_not() {
        // 8 columns: one lean site of 8 leaves a row 0.875 rich, not skin.
        let (nx, ny) = (8, 30);
        let mut phi = film(nx, ny, 16);
        // A staircase channel from the top row to row 0, crossing x = 0 on the way.
        let mut x = 2usize;
        for y in (0..16).rev() {
            set(&mut phi, nx, x, y, LEAN);
            if y % 4 == 0 {
                let next = (x + nx - 1) % nx;
                set(&mut phi, nx, next, y, LEAN);
                x = next;
            }
        }
        // The walk went 2 → 1 → 0 → 7 → 6: it wraps at row 4.
        let g = grid(nx, ny);
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!((m.skin_rows, m.skin_top_row), (0, None), "{:?}", m.porosity);
        assert!(m.percolates);
        let walled = Grid {
            periodic_x: false,
            ..g
        };
        assert!(!measure(&phi, &walled, &LEVELS).percolates, "cut at x = 0");
        // Its mirror image wraps the other way, 5 → 6 → 7 → 0 → 1.
        let mirror: Vec<f64> = (0..nx * ny)
            .map(|i| phi[(nx - 1 - i % nx) + nx * (i / nx)])
            .collect();
        assert!(measure(&mirror, &g, &LEVELS).percolates);
        assert!(!measure(&mirror, &walled, &LEVELS).percolates);
        // Close the channel at row 7.
        let row7 = (0..nx).find(|&x| phi[x + nx * 7] == LEAN).unwrap();
        set(&mut phi, nx, row7, 7, RICH);
        assert!(!measure(&phi, &g, &LEVELS).percolates);
        // A diagonal step only (8-connected) does not join.
        let mut phi = film(nx, ny, 4);
        for (x, y) in [(5, 3), (5, 2), (6, 1), (6, 0)] {
            set(&mut phi, nx, x, y, LEAN);
        }
        assert!(!measure(&phi, &g, &LEVELS).percolates);
        set(&mut phi, nx, 6, 2, LEAN);
        assert!(measure(&phi, &g, &LEVELS).percolates);
    }

    /// Under a dense skin the film never percolates, but its sublayer does when a lean channel
    /// joins the row under the skin to the wall; a rich site across the channel closes it.
    #[test]
    fn an_open_sublayer_under_a_skin_percolates() {
        let (nx, ny) = (8, 30);
        let mut phi = film(nx, ny, 16);
        for y in 0..13 {
            set(&mut phi, nx, 3, y, LEAN);
        }
        let g = grid(nx, ny);
        let m = measure(&phi, &g, &LEVELS);
        assert_eq!((m.skin_rows, m.skin_top_row), (3, Some(15)));
        assert!(!m.percolates && m.sublayer_percolates);
        // A rich site at row 6 closes the channel.
        set(&mut phi, nx, 3, 6, RICH);
        let m = measure(&phi, &g, &LEVELS);
        assert!(!m.percolates && !m.sublayer_percolates);
        // Without a skin the two are the same test.
        let mut open = film(nx, ny, 16);
        for y in 0..16 {
            set(&mut open, nx, 3, y, LEAN);
        }
        let m = measure(&open, &g, &LEVELS);
        assert_eq!(m.skin_rows, 0);
        assert!(m.percolates && m.sublayer_percolates);
    }

    #[test]
    fn the_top_surface_follows_the_row_mean_and_a_missing_film_is_none() {
        let (nx, ny) = (10, 20);
        let mut phi = film(nx, ny, 8);
        // One rich site above the film: row mean 0.079, below the surface level.
        set(&mut phi, nx, 4, 12, RICH);
        assert_eq!(top_surface(&phi, nx, 0.1), Some(7));
        // Two rich sites in a row: mean 0.148, a surface.
        set(&mut phi, nx, 5, 12, RICH);
        assert_eq!(top_surface(&phi, nx, 0.1), Some(12));
        let bath = vec![LEAN; nx * ny];
        let m = measure(&bath, &grid(nx, ny), &LEVELS);
        assert_eq!(m.top_row, None);
        assert!(m.porosity.is_empty() && !m.percolates && m.pores.count == 0);
        assert!(m.top_y(&grid(nx, ny)).is_nan());
    }
}
