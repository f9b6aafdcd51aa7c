//! Typed flag values and ranges on the command line.
//!
//! Enumerated flags parse into the libraries' own types (tasks, robots,
//! units, controllers, plants, ...) through [`typed`], built from each
//! type's `NAMES`, so `--help` lists the allowed values and clap refuses
//! any other as a usage error. Numeric flags take their ranges from the
//! libraries' [`RangeSpec`]s: the libraries' `check()` refuses a value, and
//! [`usage`] turns that error into a one-line usage error naming the flag.

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use space_core::RangeSpec;
use std::fmt::Display;
use std::str::FromStr;

/// A value parser for `T` accepting exactly `names` (listed in `--help`).
pub(crate) fn typed<T>(names: &'static [&'static str]) -> impl TypedValueParser<Value = T>
where
    T: FromStr + Clone + Send + Sync + 'static,
    T::Err: std::error::Error + Send + Sync + 'static,
{
    typed_with::<T>(names, &[])
}

/// [`typed`], also accepting the unlisted names `hidden` (aliases, or a
/// value only one subcommand takes).
pub(crate) fn typed_with<T>(
    names: &'static [&'static str],
    hidden: &'static [&'static str],
) -> impl TypedValueParser<Value = T>
where
    T: FromStr + Clone + Send + Sync + 'static,
    T::Err: std::error::Error + Send + Sync + 'static,
{
    let values = names
        .iter()
        .map(|n| PossibleValue::new(*n))
        .chain(hidden.iter().map(|n| PossibleValue::new(*n).hide(true)));
    PossibleValuesParser::new(values).try_map(|s| s.parse::<T>())
}

/// A flag's help line with its valid range.
pub(crate) fn help<T: Display>(text: &str, range: &RangeSpec<T>) -> String {
    format!("{text} (range {range})")
}

/// `value` when `range` holds it, else a usage error naming `flag` (for
/// the sizes that only the command line has: no library config holds them).
pub(crate) fn check<T>(flag: &str, range: &RangeSpec<T>, value: T) -> anyhow::Result<T>
where
    T: PartialOrd + Copy + Display,
{
    if range.contains(value) {
        Ok(value)
    } else {
        Err(out_of_range(flag, &value.to_string(), &range.to_string()))
    }
}

fn out_of_range(flag: &str, value: &str, range: &str) -> anyhow::Error {
    anyhow::Error::new(crate::UsageError(format!(
        "{flag} must be in {range}, got {value}"
    )))
}

/// The `space-core` error inside a library error, if any.
fn core_error<'a>(e: &'a (dyn std::error::Error + 'static)) -> Option<&'a space_core::Error> {
    if let Some(c) = e.downcast_ref::<space_core::Error>() {
        return Some(c);
    }
    match e.downcast_ref::<space_sim::Error>() {
        Some(space_sim::Error::Core(c)) => return Some(c),
        Some(_) => return None,
        None => {}
    }
    match e.downcast_ref::<space_policy::Error>() {
        Some(space_policy::Error::Core { source }) => Some(source),
        _ => None,
    }
}

/// A library `check()` error as a one-line usage error in the command
/// line's words: `flags` maps each config field (as the error names it) to
/// the flag that sets it. An out-of-range value reads
/// `--flag must be in RANGE, got VALUE`; any other check error keeps its
/// text with the field names replaced by the flags.
pub(crate) fn usage<E>(e: E, flags: &[(&str, &str)]) -> anyhow::Error
where
    E: std::error::Error + 'static,
{
    let flag_of = |name: &str| {
        flags
            .iter()
            .find(|(field, _)| *field == name)
            .map(|(_, flag)| *flag)
    };
    if let Some(space_core::Error::OutOfRange { name, value, range }) = core_error(&e) {
        if let Some(flag) = flag_of(name) {
            return out_of_range(flag, value, range);
        }
    }
    let mut text = e.to_string();
    for (field, flag) in flags {
        text = text.replace(&format!("`{field}`"), flag);
    }
    anyhow::Error::new(crate::UsageError(text))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ExecutorKind;

    #[test]
    fn executor_names_round_trip() {
        for name in ExecutorKind::NAMES {
            let k: ExecutorKind = name.parse().unwrap();
            assert_eq!(k.to_string(), *name);
            assert_eq!(k.name(), *name);
            assert_eq!(serde_json::to_value(k).unwrap(), *name);
        }
        assert!("magic".parse::<ExecutorKind>().is_err());
        assert!("adapter-lms".parse::<ExecutorKind>().is_err());
    }

    #[test]
    fn library_range_errors_name_the_flag() {
        let e = space_core::range::CONTROL_RATE_HZ
            .check("control_rate_hz", 1e5)
            .unwrap_err();
        let e = usage(
            space_sim::Error::from(e),
            &[("control_rate_hz", "--rate-hz")],
        );
        assert!(e.downcast_ref::<crate::UsageError>().is_some());
        assert_eq!(
            e.to_string(),
            "--rate-hz must be in (0, 100] Hz, got 100000"
        );
        let e = space_sim::Error::InvalidParameter {
            name: "kp_scale",
            value: "0".into(),
            reason: "no".into(),
        };
        let e = usage(e, &[("kp_scale", "--kp-scale")]);
        assert!(e.to_string().contains("--kp-scale"), "{e}");
        let e = check("--goals", &RangeSpec::new(1usize, 10), 0).unwrap_err();
        assert_eq!(e.to_string(), "--goals must be in [1, 10], got 0");
        assert_eq!(
            check("--goals", &RangeSpec::new(1usize, 10), 10).unwrap(),
            10
        );
    }
}
