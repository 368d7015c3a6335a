//! Float math shim: `core` has no `sqrt`/`floor` for floats without std, so
//! every module goes through libm here.

#[inline]
pub(crate) fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

#[inline]
pub(crate) fn sqrt64(x: f64) -> f64 {
    libm::sqrt(x)
}

#[inline]
pub(crate) fn floor64(x: f64) -> f64 {
    libm::floor(x)
}

#[inline]
pub(crate) fn atan2_64(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

#[inline]
pub(crate) fn ln64(x: f64) -> f64 {
    libm::log(x)
}

/// `ln(1 + x)`, accurate for small `x`.
#[inline]
pub(crate) fn ln1p64(x: f64) -> f64 {
    libm::log1p(x)
}

#[inline]
pub(crate) fn exp64(x: f64) -> f64 {
    libm::exp(x)
}

#[inline]
pub(crate) fn cos64(x: f64) -> f64 {
    libm::cos(x)
}

/// `ln(1 / (1 + e^-x))` without overflow on either side.
#[inline]
pub(crate) fn log_sigmoid64(x: f64) -> f64 {
    x.min(0.0) - ln1p64(exp64(-x.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_sigmoid_matches_the_naive_formula_and_stays_finite() {
        for x in [-30.0, -2.5, -1e-3, 0.0, 0.7, 4.0, 30.0] {
            let naive = libm::log(1.0 / (1.0 + libm::exp(-x)));
            assert!((log_sigmoid64(x) - naive).abs() < 1e-12, "{x}");
        }
        assert_eq!(log_sigmoid64(-1000.0), -1000.0);
        assert_eq!(log_sigmoid64(1000.0), 0.0);
        assert!(log_sigmoid64(f64::MAX).is_finite() && log_sigmoid64(-1e300) < -1e299);
    }
}
