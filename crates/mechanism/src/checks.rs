//! Small NaN-aware predicates: each is `false` for NaN, so `if !positive(x)` rejects NaN.

/// `x > 0` (false for NaN).
#[inline]
pub(crate) fn positive(x: f64) -> bool {
    x > 0.0
}

/// `x >= threshold` (false for NaN).
#[inline]
pub(crate) fn at_least(x: f64, threshold: f64) -> bool {
    x >= threshold
}
