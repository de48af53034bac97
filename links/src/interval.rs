//! The allowed range of a configuration number. The link config and the scenario
//! check their fields through the one [`Interval::contains`], so NaN and the
//! bounds are treated alike everywhere.

use std::fmt;

/// Allowed values from `lo` to `hi`, closed above and closed or open below. NaN lies
/// in none; `f64::MAX` as a bound means "finite", `f64::INFINITY` lets `inf` in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    lo: f64,
    hi: f64,
    open_below: bool,
}

impl Interval {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Interval {
            lo,
            hi,
            open_below: false,
        }
    }

    /// `(lo, hi]`: for quantities that must be strictly positive.
    pub const fn open_below(lo: f64, hi: f64) -> Self {
        Interval {
            lo,
            hi,
            open_below: true,
        }
    }

    /// Whether `v` is allowed.
    pub fn contains(self, v: f64) -> bool {
        let above = if self.open_below {
            v > self.lo
        } else {
            v >= self.lo
        };
        above && v <= self.hi
    }
}

/// `[lo, hi]` or `(lo, hi]`.
impl fmt::Display for Interval {
    fn fmt(&self, out: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.open_below { '(' } else { '[' };
        write!(out, "{open}{}, {}]", self.lo, self.hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_nan_and_display() {
        let unit = Interval::closed(0.0, 1.0);
        assert!(unit.contains(0.0) && unit.contains(1.0) && !unit.contains(1.5));
        assert!(!unit.contains(f64::NAN));
        let pos = Interval::open_below(0.0, 10.0);
        assert!(!pos.contains(0.0) && pos.contains(10.0));
        let finite = Interval::closed(0.0, f64::MAX);
        assert!(!finite.contains(f64::INFINITY));
        assert_eq!(unit.to_string(), "[0, 1]");
        assert_eq!(pos.to_string(), "(0, 10]");
    }
}
