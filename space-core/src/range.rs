//! Valid ranges of user-set values: every setting a user can set has one
//! default and one [`RangeSpec`], defined once next to the type it
//! configures and checked once by that type's `check()`; the command line
//! shows the same range in its `--help` and its usage errors.

use crate::{Error, Result};
use std::fmt;

/// An interval of valid values for one setting, with its unit.
///
/// ```
/// use space_core::RangeSpec;
/// const RATE: RangeSpec<f64> = RangeSpec::new(0.0, 100.0).open_below().unit("Hz");
/// assert_eq!(RATE.to_string(), "(0, 100] Hz");
/// assert!(RATE.contains(15.0) && !RATE.contains(0.0) && !RATE.contains(f64::NAN));
/// assert!(RATE.check("control_rate_hz", 1e5).is_err());
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RangeSpec<T> {
    /// Lower bound.
    pub min: T,
    /// Upper bound.
    pub max: T,
    /// Whether `min` itself is excluded.
    pub min_open: bool,
    /// Whether `max` itself is excluded.
    pub max_open: bool,
    /// Unit, for messages (`""` for counts and ratios).
    pub unit: &'static str,
}

impl<T> RangeSpec<T> {
    /// The closed interval `[min, max]`.
    pub const fn new(min: T, max: T) -> Self {
        Self {
            min,
            max,
            min_open: false,
            max_open: false,
            unit: "",
        }
    }

    /// The same interval without its lower bound.
    pub const fn open_below(mut self) -> Self {
        self.min_open = true;
        self
    }

    /// The same interval without its upper bound.
    pub const fn open_above(mut self) -> Self {
        self.max_open = true;
        self
    }

    /// The same interval, with a unit for messages.
    pub const fn unit(mut self, unit: &'static str) -> Self {
        self.unit = unit;
        self
    }
}

impl<T: PartialOrd + Copy + fmt::Display> RangeSpec<T> {
    /// Whether `v` is in the interval (never for NaN).
    pub fn contains(&self, v: T) -> bool {
        let above = if self.min_open {
            v > self.min
        } else {
            v >= self.min
        };
        let below = if self.max_open {
            v < self.max
        } else {
            v <= self.max
        };
        above && below
    }

    /// `v`, or [`Error::OutOfRange`] naming the setting `name`.
    pub fn check(&self, name: &'static str, v: T) -> Result<T> {
        if self.contains(v) {
            Ok(v)
        } else {
            Err(Error::OutOfRange {
                name,
                value: v.to_string(),
                range: self.to_string(),
            })
        }
    }
}

impl<T: fmt::Display> fmt::Display for RangeSpec<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}{}, {}{}",
            if self.min_open { '(' } else { '[' },
            self.min,
            self.max,
            if self.max_open { ')' } else { ']' }
        )?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// Default policy (command) rate of an [`Arm`](crate::Arm), Hz: the rate of
/// the paper's policies (the simulated arms, the hand-held source, the
/// linear arm).
pub const DEFAULT_CONTROL_RATE_HZ: f64 = 15.0;

/// Valid policy (command) rates, Hz (a simulated arm also needs at least
/// two physics steps per tick).
pub const CONTROL_RATE_HZ: RangeSpec<f64> = RangeSpec::new(0.0, 100.0).open_below().unit("Hz");

/// Valid worker-thread counts (training shards, recording and evaluation
/// workers).
pub const WORKER_THREADS: RangeSpec<usize> = RangeSpec::new(1, 256);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_open_and_closed() {
        let r = RangeSpec::new(0.0, 1.0).open_above();
        assert!(r.contains(0.0) && r.contains(0.5) && !r.contains(1.0));
        assert!(!r.contains(f64::NAN) && !r.contains(f64::INFINITY));
        assert_eq!(r.to_string(), "[0, 1)");
        let n = RangeSpec::new(1usize, 10);
        assert!(n.contains(1) && n.contains(10) && !n.contains(0) && !n.contains(usize::MAX));
        assert_eq!(n.to_string(), "[1, 10]");
    }

    #[test]
    fn check_names_the_setting_and_the_range() {
        let e = CONTROL_RATE_HZ.check("control_rate_hz", 0.0).unwrap_err();
        match &e {
            Error::OutOfRange { name, value, range } => {
                assert_eq!(*name, "control_rate_hz");
                assert_eq!(value, "0");
                assert_eq!(range, "(0, 100] Hz");
            }
            other => panic!("{other}"),
        }
        assert!(e.to_string().contains("(0, 100] Hz"), "{e}");
        assert_eq!(CONTROL_RATE_HZ.check("r", 100.0).unwrap(), 100.0);
        assert!(CONTROL_RATE_HZ.contains(DEFAULT_CONTROL_RATE_HZ));
        assert!(WORKER_THREADS.check("threads", 0).is_err());
        assert!(WORKER_THREADS.check("threads", 256).is_ok());
    }
}
