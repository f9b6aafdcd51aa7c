//! The `mcap_reader` harness: bytes → [`EpisodeReader::from_bytes`] → every
//! episode up to the first damage (what `read_episodes_partial` returns).
//!
//! Shared, by `#[path]`, between the fuzz target
//! (`fuzz/fuzz_targets/mcap_reader.rs`) and the stable regression test
//! (`space-core/tests/fuzz_regressions.rs`), so both check the same things:
//!
//! - nothing panics, and the reader stays fused after its error or its end;
//! - a failure is an error naming the input;
//! - every episode returned is one the crate's writer would accept
//!   (unique ids, finite metadata numbers, per-step vector lengths matching
//!   the names);
//! - the reader's count of complete episodes matches what it returned.
//!
//! Allocation is bounded by the reader's record length limit; the fuzz runs
//! enforce it with libFuzzer's `-malloc_limit_mb` (see `fuzz/README.md`).

use space_core::dataset::{Episode, EpisodeReader};

/// The name the input is read under; every error must name it.
const NAME: &str = "fuzz-input.mcap";

/// Runs one input; returns the number of complete episodes read and whether
/// the read ended in an error.
pub(crate) fn run(data: &[u8]) -> (usize, bool) {
    let mut reader = match EpisodeReader::from_bytes(NAME, data.to_vec()) {
        Ok(r) => r,
        Err(e) => {
            assert!(
                data.is_empty(),
                "from_bytes refused {} bytes: {e}",
                data.len()
            );
            assert!(
                e.to_string().contains(NAME),
                "error does not name the input: {e}"
            );
            return (0, true);
        }
    };
    let mut episodes = 0;
    let mut ids = std::collections::HashSet::new();
    let mut failed = false;
    while let Some(item) = reader.next() {
        match item {
            Ok(episode) => {
                check_episode(&episode);
                assert!(ids.insert(episode.meta.episode_id), "duplicate episode id");
                episodes += 1;
                assert_eq!(reader.episodes_read(), episodes);
            }
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains(NAME), "error does not name the input: {msg}");
                failed = true;
                break;
            }
        }
    }
    assert!(
        reader.next().is_none(),
        "reader yielded after its end or error"
    );
    assert_eq!(reader.episodes_read(), episodes);
    (episodes, failed)
}

/// An episode as the crate's writer would accept it.
fn check_episode(ep: &Episode) {
    let m = &ep.meta;
    assert!(
        m.control_rate_hz.is_finite(),
        "control rate {}",
        m.control_rate_hz
    );
    for (name, gains) in &m.controller.gains {
        assert!(
            gains.iter().all(|g| g.is_finite()),
            "gain {name}: {gains:?}"
        );
    }
    assert!(ep.steps.len() <= u32::MAX as usize);
    let (nj, nt) = (m.joint_names.len(), m.task_obs_names.len());
    for (i, s) in ep.steps.iter().enumerate() {
        let (j, t) = (s.joint_positions.len(), s.task_obs.len());
        assert!(
            nj == 0 || j == 0 || j == nj,
            "episode {} step {i}: {j} joint positions for {nj} joint names",
            m.episode_id
        );
        assert!(
            nt == 0 || t == nt,
            "episode {} step {i}: {t} task observations for {nt} names",
            m.episode_id
        );
    }
}
