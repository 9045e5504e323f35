//! The Fourier-banded solver's pseudo-inverse and its functions of L on an x-periodic strip with
//! free surfaces in y: exact against the CSR operator and against a direct solve of the
//! bordered system.

// Dense elimination and assembly read more plainly as index loops.
#![allow(clippy::needless_range_loop)]

mod common;
use common::scene;
use sphch::linsolve::fourier_banded::FourierBanded;
use sphch::linsolve::{LinearSolver, Multiplier};
use sphch::scene::Scene;

const STRIP: &str = "domain.boundary=[\"periodic\",\"free_surface\"]";

fn strips() -> Vec<Scene> {
    vec![
        scene(&["domain.particles=[12,20]", STRIP]),
        // The wide kernel (h = 3.1, support 9.3): the periodic axis must exceed twice the support.
        scene(&[
            "domain.particles=[20,24]",
            STRIP,
            "kernel.support_radius=9.3",
        ]),
        scene(&["domain.particles=[13,20]", STRIP]),
    ]
}

/// A right-hand side with every Fourier mode along x, mode 0 included (its lines' means differ).
fn rhs(s: &Scene) -> Vec<f64> {
    let (n, nx) = (s.len(), s.lattice.counts[0]);
    let mut r: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.5 + 0.3 * (i / nx) as f64 / 20.0)
        .collect();
    let (vr, v): (f64, f64) = (
        s.volume.iter().zip(&r).map(|(v, r)| v * r).sum(),
        s.volume.iter().sum(),
    );
    r.iter_mut().for_each(|x| *x -= vr / v);
    r
}

/// Solve the dense system `a x = b` by Gaussian elimination with partial pivoting.
fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))
            .unwrap();
        a.swap(k, p);
        b.swap(k, p);
        for i in k + 1..n {
            let f = a[i][k] / a[k][k];
            if f != 0.0 {
                for j in k..n {
                    a[i][j] -= f * a[k][j];
                }
                b[i] -= f * b[k];
            }
        }
    }
    let mut x = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|j| a[k][j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k][k];
    }
    x
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, v| m.max(v.abs()))
}

#[test]
fn pseudo_inverse_solves_minus_l_y_with_v_mean_free_y() {
    for s in strips() {
        let n = s.len();
        let [nx, ny] = [s.lattice.counts[0], s.lattice.counts[1]];
        let mut fb = FourierBanded::new(&s.laplacian, [nx, ny], 0).unwrap();
        let r = rhs(&s);
        // The check below must see mode 0: the line sums of r are far from equal.
        let line_sums: Vec<f64> = r.chunks(nx).map(|l| l.iter().sum()).collect();
        assert!(max_abs(&line_sums) > 0.5, "{line_sums:?}");
        let mut y = vec![0.0; n];
        assert!(fb.pseudo_inverse(&r, &mut y));
        // −L y = r through the CSR product.
        let mut ly = vec![0.0; n];
        s.laplacian.apply_csr(&y, &mut ly);
        let res = ly
            .iter()
            .zip(&r)
            .map(|(l, r)| (-l - r).abs())
            .fold(0.0, f64::max);
        assert!(res < 1e-10 * max_abs(&r), "{nx}×{ny}: residual {res:e}");
        let vy: f64 = s.volume.iter().zip(&y).map(|(v, y)| v * y).sum();
        let scale: f64 = s.volume.iter().zip(&y).map(|(v, y)| v * y.abs()).sum();
        assert!(vy.abs() < 1e-12 * scale, "{nx}×{ny}: Σ V y = {vy:e}");
        // The bordered system [−L V⁻¹·… ] : [−L, 1; Vᵀ, 0] [y; λ] = [r; 0], solved directly.
        let mut a = vec![vec![0.0; n + 1]; n + 1];
        let m = s.laplacian.matrix();
        for i in 0..n {
            let row = m.row(i);
            for (&j, &v) in row.col_indices().iter().zip(row.values()) {
                a[i][j] = -v;
            }
            a[i][n] = 1.0;
            a[n][i] = s.volume[i];
        }
        let mut b = r.clone();
        b.push(0.0);
        let direct = dense_solve(a, b);
        assert!(direct[n].abs() < 1e-10, "multiplier {}", direct[n]);
        let diff = y
            .iter()
            .zip(&direct)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(
            diff < 1e-10 * max_abs(&direct),
            "{nx}×{ny}: differs from the bordered solve by {diff:e}"
        );
    }
}

#[test]
fn apply_pair_matches_the_operator_and_the_solve() {
    for s in strips() {
        let n = s.len();
        let [nx, ny] = [s.lattice.counts[0], s.lattice.counts[1]];
        let mut fb = FourierBanded::new(&s.laplacian, [nx, ny], 0).unwrap();
        let r = rhs(&s);
        let (mut y1, mut y2) = (vec![0.0; n], vec![0.0; n]);
        // Before a prepare the solves are not available.
        assert!(!fb.apply_pair(&r, (Multiplier::Solve, &mut y1), None));
        fb.prepare(0.7, 1.3).unwrap();
        let mut minus_lr = vec![0.0; n];
        s.laplacian.apply_csr(&r, &mut minus_lr);
        minus_lr.iter_mut().for_each(|v| *v = -*v);
        let mut solved = vec![0.0; n];
        fb.solve(&r, &mut solved).unwrap();
        let mut solved_l = vec![0.0; n];
        fb.solve(&minus_lr, &mut solved_l).unwrap();
        let mut pinv = vec![0.0; n];
        assert!(fb.pseudo_inverse(&r, &mut pinv));
        let close = |a: &[f64], b: &[f64], what: &str| {
            let d = a
                .iter()
                .zip(b)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            assert!(d < 1e-11 * max_abs(b), "{nx}×{ny} {what}: differs by {d:e}");
        };
        for (m1, m2, e1, e2) in [
            (
                Multiplier::PseudoInverse,
                Multiplier::MinusLaplacian,
                &pinv,
                &minus_lr,
            ),
            (
                Multiplier::SolveMinusLaplacian,
                Multiplier::Solve,
                &solved_l,
                &solved,
            ),
        ] {
            assert!(fb.apply_pair(&r, (m1, &mut y1), Some((m2, &mut y2))));
            close(&y1, e1, &format!("{m1:?}"));
            close(&y2, e2, &format!("{m2:?}"));
            assert!(fb.apply_pair(&r, (m2, &mut y2), None));
            close(&y2, e2, &format!("{m2:?} alone"));
        }
    }
}
