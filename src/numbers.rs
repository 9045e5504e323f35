//! Numbers for people: every quantity `sphch check` reports, and the notes and messages a run
//! prints, are formatted here, so that a small or a large one shows.

/// `x` to four significant digits, in exponent form for |x| < 1e-3 or |x| ≥ 1e5: a binodal of
/// 2.1e-9 prints as `2.100e-9`, not `0.0000000`; 0 prints as `0`.
pub fn sig(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    if !x.is_finite() {
        return x.to_string();
    }
    // Rounded to four digits first, so that 9.99996 prints as 10.00 and 99999.7 as 1.000e5.
    let exp = format!("{x:.3e}");
    let r: f64 = exp.parse().unwrap_or(x);
    if r.abs() < 1e-3 || r.abs() >= 1e5 {
        return exp;
    }
    let digits = (3 - r.abs().log10().floor() as i32).max(0) as usize;
    format!("{r:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::sig;

    #[test]
    fn four_significant_digits_and_exponents_beyond_1e_3_and_1e5() {
        for (x, want) in [
            (0.0, "0"),
            (-0.0, "0"),
            (20.91394, "20.91"),
            (1.16, "1.160"),
            (1374.28, "1374"),
            (12345.6, "12350"),
            (99999.7, "1.000e5"),
            (2.4258e7, "2.426e7"),
            (0.5, "0.5000"),
            (0.0197123, "0.01971"),
            (0.00099996, "0.001000"),
            (2.1e-9, "2.100e-9"),
            (4.1e-8, "4.100e-8"),
            (-9.3e-6, "-9.300e-6"),
            (9.99996, "10.00"),
            (-0.290061, "-0.2901"),
        ] {
            assert_eq!(sig(x), want, "{x}");
        }
        assert_eq!(sig(f64::INFINITY), "inf");
    }
}
