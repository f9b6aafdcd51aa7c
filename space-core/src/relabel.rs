//! Relabelling: Cartesian state deltas from any recorded pose stream.
//!
//! A stream of `n` TCP poses `p_0 … p_{n−1}` (a robot with or without
//! recorded commands, a hand-held gripper, kinesthetic teaching) gives `n − 1`
//! per-step deltas `Δp_t = p_{t+1} ⊖ p_t` (docs/method.md, docs/conventions.md).
//! For training, the action at step `t` is `Δp_t` with the gripper target of step `t`; the last
//! step has no successor and is padded with a zero-motion action, gripper
//! held, and masked.
//!
//! Chunks are *per-step* deltas (not cumulative from the chunk start); steps
//! past the end of the episode repeat the final zero-motion, gripper-held
//! action and are masked out of the loss.

use crate::interfaces::Action;
use crate::{CartesianDelta, Error, Pose, Result, RotationConvention, Vec6};

/// Per-step deltas `p_{t+1} ⊖ p_t` of a pose stream, written into `out`
/// (cleared first; `poses.len() − 1` entries, none for fewer than 2 poses).
pub fn state_deltas_into(poses: &[Pose], out: &mut Vec<CartesianDelta>) {
    out.clear();
    out.extend(poses.windows(2).map(|w| w[0].delta_to(&w[1])));
}

/// Per-step deltas `p_{t+1} ⊖ p_t` of a pose stream.
///
/// ```
/// use nalgebra::{UnitQuaternion, Vector3};
/// use space_core::{relabel, Pose};
/// let poses: Vec<Pose> = (0..4)
///     .map(|i| Pose::new(Vector3::new(0.01 * i as f64, 0.0, 0.3), UnitQuaternion::identity()))
///     .collect();
/// let d = relabel::state_deltas(&poses);
/// assert_eq!(d.len(), 3);
/// assert!((d[2].lin.x - 0.01).abs() < 1e-12);
/// ```
pub fn state_deltas(poses: &[Pose]) -> Vec<CartesianDelta> {
    let mut out = Vec::with_capacity(poses.len().saturating_sub(1));
    state_deltas_into(poses, &mut out);
    out
}

/// The multi-step delta `p_{t+k} ⊖ p_t` (the motion over `k` steps).
pub fn cumulative_delta(poses: &[Pose], t: usize, k: usize) -> Result<CartesianDelta> {
    let end = t
        .checked_add(k)
        .filter(|&e| e < poses.len())
        .ok_or_else(|| Error::ShapeMismatch {
            expected: format!("at least {} poses", t.saturating_add(k).saturating_add(1)),
            got: format!("{} poses", poses.len()),
        })?;
    Ok(poses[t].delta_to(&poses[end]))
}

/// Per-step training actions of an episode, one per step: `Δp_t` with the
/// gripper target of step `t`, rotation written in `conv`. The last action is
/// the zero-motion padding (gripper held); `valid[t]` is false for it.
///
/// `grippers` gives the absolute gripper target per step (same length as
/// `poses`).
pub fn actions_from_poses(
    poses: &[Pose],
    grippers: &[f64],
    conv: RotationConvention,
) -> Result<(Vec<Action>, Vec<bool>)> {
    if poses.len() != grippers.len() {
        return Err(Error::ShapeMismatch {
            expected: format!("{} gripper targets (one per pose)", poses.len()),
            got: grippers.len().to_string(),
        });
    }
    let n = poses.len();
    let mut actions = Vec::with_capacity(n);
    let mut valid = Vec::with_capacity(n);
    for t in 0..n {
        if t + 1 < n {
            actions.push(Action {
                motion: poses[t].delta_to(&poses[t + 1]).to_vector(conv),
                gripper: grippers[t],
            });
            valid.push(true);
        } else {
            actions.push(Action {
                motion: Vec6::zeros(),
                gripper: grippers[t],
            });
            valid.push(false);
        }
    }
    Ok((actions, valid))
}

/// Per-step training actions from recorded commands instead of deltas (the
/// control-command baseline): action `t` is command `t`; steps without a
/// following pose are padded and masked as in [`actions_from_poses`].
pub fn actions_from_commands(
    commands: &[Vec6],
    grippers: &[f64],
) -> Result<(Vec<Action>, Vec<bool>)> {
    if commands.len() != grippers.len() {
        return Err(Error::ShapeMismatch {
            expected: format!("{} gripper targets (one per command)", commands.len()),
            got: grippers.len().to_string(),
        });
    }
    let n = commands.len();
    let mut actions = Vec::with_capacity(n);
    let mut valid = Vec::with_capacity(n);
    for t in 0..n {
        let last = t + 1 == n;
        actions.push(Action {
            motion: if last { Vec6::zeros() } else { commands[t] },
            gripper: grippers[t],
        });
        valid.push(!last);
    }
    Ok((actions, valid))
}

/// The training chunk starting at step `t`: `chunk.len()` per-step actions
/// from `actions` (as made by [`actions_from_poses`]), padded past the end
/// with the final zero-motion action (gripper held) and masked.
pub fn chunk_at(
    actions: &[Action],
    valid: &[bool],
    t: usize,
    chunk: &mut [Action],
    mask: &mut [bool],
) -> Result<()> {
    if actions.is_empty() || actions.len() != valid.len() || t >= actions.len() {
        return Err(Error::ShapeMismatch {
            expected: format!("t < {} with one mask entry per action", actions.len()),
            got: format!("t = {t}, {} mask entries", valid.len()),
        });
    }
    if chunk.len() != mask.len() {
        return Err(Error::ShapeMismatch {
            expected: format!("mask of length {}", chunk.len()),
            got: mask.len().to_string(),
        });
    }
    let last = actions[actions.len() - 1];
    let pad = Action {
        motion: Vec6::zeros(),
        gripper: last.gripper,
    };
    for (k, (c, m)) in chunk.iter_mut().zip(mask.iter_mut()).enumerate() {
        match actions.get(t + k) {
            Some(a) => {
                *c = *a;
                *m = valid[t + k];
            }
            None => {
                *c = pad;
                *m = false;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn stream(n: usize) -> Vec<Pose> {
        (0..n)
            .map(|i| {
                let f = i as f64;
                Pose::new(
                    Vector3::new(0.4 + 0.01 * f, 0.002 * f * f, 0.3),
                    UnitQuaternion::from_euler_angles(3.1, 0.0, 0.05 * f),
                )
            })
            .collect()
    }

    #[test]
    fn deltas_integrate_back_to_the_stream() {
        let poses = stream(30);
        let d = state_deltas(&poses);
        assert_eq!(d.len(), 29);
        let mut p = poses[0];
        for (i, di) in d.iter().enumerate() {
            p = p.apply_delta(di);
            assert!(p.distance(&poses[i + 1]) < 1e-12);
        }
        // the cumulative delta equals the composition of the per-step ones
        let c = cumulative_delta(&poses, 3, 5).unwrap();
        assert!(poses[3].apply_delta(&c).distance(&poses[8]) < 1e-12);
        assert!(cumulative_delta(&poses, 25, 5).is_err());
        assert!(state_deltas(&poses[..1]).is_empty());
    }

    #[test]
    fn actions_and_chunks_pad_and_mask() {
        let poses = stream(6);
        let grip = [0.0, 0.0, 1.0, 1.0, 1.0, 0.5];
        let (a, v) = actions_from_poses(&poses, &grip, RotationConvention::EulerXyz).unwrap();
        assert_eq!(a.len(), 6);
        assert_eq!(v, vec![true, true, true, true, true, false]);
        assert!((a[0].motion[5] - 0.05).abs() < 1e-12); // yaw step in Euler
        assert_eq!(a[5].motion, Vec6::zeros());
        let mut chunk = [Action::default(); 4];
        let mut mask = [true; 4];
        chunk_at(&a, &v, 4, &mut chunk, &mut mask).unwrap();
        assert_eq!(mask, [true, false, false, false]);
        assert_eq!(chunk[0], a[4]);
        for c in &chunk[1..] {
            assert_eq!(c.motion, Vec6::zeros());
            assert_eq!(c.gripper, 0.5);
        }
        assert!(chunk_at(&a, &v, 6, &mut chunk, &mut mask).is_err());
        assert!(actions_from_poses(&poses, &grip[..3], RotationConvention::EulerXyz).is_err());
    }

    #[test]
    fn command_actions() {
        let cmds = vec![Vec6::repeat(0.01); 3];
        let (a, v) = actions_from_commands(&cmds, &[0.0, 1.0, 1.0]).unwrap();
        assert_eq!(v, vec![true, true, false]);
        assert_eq!(a[1].motion, Vec6::repeat(0.01));
        assert_eq!(a[2].motion, Vec6::zeros());
    }
}
