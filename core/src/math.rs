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
pub(crate) fn ln64(x: f64) -> f64 {
    libm::log(x)
}

#[inline]
pub(crate) fn cos64(x: f64) -> f64 {
    libm::cos(x)
}
