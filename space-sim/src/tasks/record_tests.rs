//! Unit tests of `record` (layout names, configuration checks).
use super::*;
use std::str::FromStr;

#[test]
fn layout_names_round_trip() {
    for (m, name) in LayoutMode::ALL.into_iter().zip(LayoutMode::NAMES) {
        assert_eq!(m.to_string(), *name);
        assert_eq!(LayoutMode::from_str(name).unwrap(), m);
        assert_eq!(serde_json::to_value(m).unwrap(), *name);
    }
    assert!(LayoutMode::from_str("sideways").is_err());
}

#[test]
fn sizes_have_ranges_checked_before_any_work() {
    RecordConfig::default().check().unwrap();
    let name_of = |c: RecordConfig| match c.check() {
        Err(Error::Core(space_core::Error::OutOfRange { name, .. })) => name,
        other => panic!("{other:?}"),
    };
    for n in [0, 10_001, 100_000_000, usize::MAX] {
        let c = RecordConfig {
            episodes: n,
            ..Default::default()
        };
        assert_eq!(name_of(c.clone()), "episodes");
        // record() refuses it without reserving anything.
        assert!(record(&c).is_err());
    }
    for t in [0, 257, usize::MAX] {
        let c = RecordConfig {
            threads: t,
            ..Default::default()
        };
        assert_eq!(name_of(c), "threads");
    }
    for units in [0, 1001, usize::MAX] {
        let c = RecordConfig {
            fleet: Some(Fleet {
                units,
                ..Default::default()
            }),
            ..Default::default()
        };
        assert_eq!(name_of(c), "fleet.units");
    }
    for spread in [-0.1, 1.5, f64::NAN] {
        let c = RecordConfig {
            fleet: Some(Fleet {
                spread,
                ..Default::default()
            }),
            ..Default::default()
        };
        assert_eq!(name_of(c), "fleet.spread");
    }
    let c = RecordConfig {
        arm: ArmSpec::default().with_rate_hz(1e5),
        ..Default::default()
    };
    assert_eq!(name_of(c), "control_rate_hz");
}
