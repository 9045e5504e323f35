//! SPH smoothing kernels. The trait exists because the quintic spline of the paper is not the only
//! sensible choice (Wendland kernels avoid the pairing instability), and tests compare kernels.

/// A radially symmetric smoothing kernel W(r) with compact support.
pub trait Kernel: Send + Sync {
    /// Distance beyond which W and dW/dr vanish.
    fn support_radius(&self) -> f64;
    /// W(r), normalised so that its integral over the space of the kernel's dimension is 1.
    fn w(&self, r: f64) -> f64;
    /// dW/dr.
    fn dw_dr(&self, r: f64) -> f64;
}

/// The quintic spline of Morris, Fox & Zhu (1997): support 3h.
#[derive(Clone, Debug)]
pub struct QuinticSpline {
    h: f64,
    sigma: f64,
}

impl QuinticSpline {
    /// `smoothing_length` h in length units; `dim` is 1, 2 or 3.
    pub fn new(smoothing_length: f64, dim: usize) -> Self {
        let h = smoothing_length;
        let sigma = match dim {
            1 => 1.0 / (120.0 * h),
            2 => 7.0 / (478.0 * std::f64::consts::PI * h * h),
            3 => 1.0 / (120.0 * std::f64::consts::PI * h * h * h),
            _ => panic!("quintic spline defined for 1, 2 and 3 dimensions, not {dim}"),
        };
        QuinticSpline { h, sigma }
    }

    /// A quintic spline whose support (3h) is `support_radius`.
    pub fn with_support(support_radius: f64, dim: usize) -> Self {
        Self::new(support_radius / 3.0, dim)
    }

    pub fn smoothing_length(&self) -> f64 {
        self.h
    }
}

/// `x^n` of the positive part: the spline's brackets are dropped where negative.
#[inline]
fn pos_pow(x: f64, n: i32) -> f64 {
    if x > 0.0 {
        x.powi(n)
    } else {
        0.0
    }
}

impl Kernel for QuinticSpline {
    fn support_radius(&self) -> f64 {
        3.0 * self.h
    }

    fn w(&self, r: f64) -> f64 {
        let q = r / self.h;
        self.sigma * (pos_pow(3.0 - q, 5) - 6.0 * pos_pow(2.0 - q, 5) + 15.0 * pos_pow(1.0 - q, 5))
    }

    fn dw_dr(&self, r: f64) -> f64 {
        let q = r / self.h;
        -5.0 * self.sigma / self.h
            * (pos_pow(3.0 - q, 4) - 6.0 * pos_pow(2.0 - q, 4) + 15.0 * pos_pow(1.0 - q, 4))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Composite Simpson on [0, 3h] of the radial integrand in `dim` dimensions.
    fn radial_integral(k: &QuinticSpline, dim: usize) -> f64 {
        let n = 30_000;
        let b = k.support_radius();
        let dr = b / n as f64;
        let shell = |r: f64| match dim {
            1 => 2.0,
            2 => 2.0 * PI * r,
            _ => 4.0 * PI * r * r,
        };
        let f = |r: f64| k.w(r) * shell(r);
        let mut s = f(0.0) + f(b);
        for i in 1..n {
            s += f(i as f64 * dr) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * dr / 3.0
    }

    #[test]
    fn integrates_to_one_in_1d_2d_3d() {
        for dim in 1..=3 {
            let k = QuinticSpline::new(1.3, dim);
            let i = radial_integral(&k, dim);
            assert!((i - 1.0).abs() < 1e-9, "dim {dim}: integral {i}");
        }
    }

    #[test]
    fn derivative_matches_finite_difference() {
        let k = QuinticSpline::with_support(3.1, 2);
        let eps = 1e-6;
        for i in 1..300 {
            let r = i as f64 * 0.0103;
            let fd = (k.w(r + eps) - k.w(r - eps)) / (2.0 * eps);
            let scale = k.dw_dr(1.0).abs();
            assert!(
                (fd - k.dw_dr(r)).abs() < 1e-7 * scale,
                "r={r}: {fd} vs {}",
                k.dw_dr(r)
            );
        }
    }

    #[test]
    fn compact_support_and_smooth_at_the_edge() {
        let k = QuinticSpline::new(1.0, 2);
        assert_eq!(k.w(3.0), 0.0);
        assert_eq!(k.w(3.5), 0.0);
        assert_eq!(k.dw_dr(3.2), 0.0);
        assert!(k.w(2.999) > 0.0 && k.w(2.999) < 1e-12);
        assert!(k.dw_dr(0.0).abs() < 1e-15, "W'(0) = 0 by symmetry");
    }
}
