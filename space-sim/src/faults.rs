//! Faults injected into a simulated arm during a rollout: a missing pose
//! reading, a latency spike, a torque-limit hit, an object slipping from the
//! grasp.
//!
//! A [`FaultPlan`] is set on a [`SimArm`](crate::arm::SimArm) with
//! [`SimArm::set_faults`](crate::arm::SimArm::set_faults) (or on a task
//! environment through [`Embodiment::set_faults`](crate::tasks::Embodiment::set_faults))
//! and applies to every episode from its reset on; times are seconds since
//! the episode's reset. Each fault acts where it would on a real robot:
//!
//! | fault | where | what the rest of the stack sees |
//! |---|---|---|
//! | sensor dropout | the pose sensor | the tick reports the last good pose *and its time stamp* again (the executor skips the adapter update, see `space_core::exec`) |
//! | latency spike | the state stream from the robot to the policy host | the pose reading lags by the extra latency, and so does the pose each delta command is applied to; time stamps say when the sample was taken. The joint-level torque loop, which runs on the robot's controller, keeps the unit's own latency |
//! | torque-limit hit | the actuators | torques saturate at a fraction of the effort limits |
//! | grasp slip | the gripper (rapier plant only) | the held object leaves the fingers and falls; the fingers cannot re-grasp it until the gripper opens |
//!
//! Every injected fault is logged as a [`FaultEvent`] (at most
//! [`MAX_FAULT_EVENTS`] per episode, counted beyond that), which rollouts
//! copy into their outcome so a sweep records what happened to each run.
//! Dropouts draw from their own RNG stream seeded from the episode's sensor
//! seed, so a plan without dropouts leaves every other random number, and a
//! rollout without faults every bit, unchanged.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Most fault events logged per episode (further ones are only counted).
pub const MAX_FAULT_EVENTS: usize = 256;

/// A time window, s since the episode's reset.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// Start, s. Must be finite and ≥ 0.
    pub start_s: f64,
    /// Length, s. Must be finite and > 0.
    pub duration_s: f64,
}

impl Window {
    /// Whether time `t` (s) falls in the window.
    pub fn contains(&self, t: f64) -> bool {
        t >= self.start_s && t < self.start_s + self.duration_s
    }

    fn check(&self, name: &'static str) -> Result<()> {
        if !(self.start_s.is_finite()
            && self.start_s >= 0.0
            && self.duration_s.is_finite()
            && self.duration_s > 0.0)
        {
            return Err(Error::InvalidParameter {
                name,
                value: format!("start {} s, duration {} s", self.start_s, self.duration_s),
                reason: "needs a finite start >= 0 s and a finite duration > 0 s".into(),
            });
        }
        Ok(())
    }
}

/// A latency spike: extra delay on the pose reading the policy and the
/// command interface see (not on the robot's joint-level loop).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencySpike {
    /// When.
    pub window: Window,
    /// Extra latency, s, on top of the unit's. In (0, 1] s.
    pub extra_s: f64,
}

/// A torque-limit hit: the actuators saturate at a fraction of their limits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TorqueLimit {
    /// When.
    pub window: Window,
    /// Fraction of the URDF effort limits available, in [0, 1].
    pub scale: f64,
}

/// Which faults to inject (all off by default; see the [module docs](self)).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FaultPlan {
    /// Probability per control tick that the pose reading is missing, in
    /// [0, 1]. Default 0.
    pub dropout_prob: f64,
    /// A window in which every pose reading is missing. Default none.
    pub dropout: Option<Window>,
    /// A latency spike. Default none.
    pub latency_spike: Option<LatencySpike>,
    /// A torque-limit hit. Default none.
    pub torque_limit: Option<TorqueLimit>,
    /// Make the held object slip this long (s, ≥ 0) after a grasp is made;
    /// once per episode. Default none.
    pub grasp_slip_after_s: Option<f64>,
}

impl FaultPlan {
    /// Whether the plan injects nothing.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// The standard mix `space eval --faults all` injects: 5 % dropped
    /// readings, all readings missing for 0.2 s at 1.5 s, a 150 ms latency
    /// spike for 0.5 s at 2 s, torques capped at 30 % for 0.4 s at 3 s, and a
    /// slip 0.5 s after the first grasp.
    #[must_use]
    pub fn standard() -> Self {
        Self {
            dropout_prob: 0.05,
            dropout: Some(Window {
                start_s: 1.5,
                duration_s: 0.2,
            }),
            latency_spike: Some(LatencySpike {
                window: Window {
                    start_s: 2.0,
                    duration_s: 0.5,
                },
                extra_s: 0.15,
            }),
            torque_limit: Some(TorqueLimit {
                window: Window {
                    start_s: 3.0,
                    duration_s: 0.4,
                },
                scale: 0.3,
            }),
            grasp_slip_after_s: Some(0.5),
        }
    }

    /// Checks every setting's range.
    pub fn check(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.dropout_prob) {
            return Err(Error::InvalidParameter {
                name: "dropout_prob",
                value: self.dropout_prob.to_string(),
                reason: "a probability per tick, in [0, 1]".into(),
            });
        }
        if let Some(w) = &self.dropout {
            w.check("dropout")?;
        }
        if let Some(l) = &self.latency_spike {
            l.window.check("latency_spike.window")?;
            if !(l.extra_s > 0.0 && l.extra_s <= 1.0) {
                return Err(Error::InvalidParameter {
                    name: "latency_spike.extra_s",
                    value: l.extra_s.to_string(),
                    reason: "extra latency must be in (0, 1] s".into(),
                });
            }
        }
        if let Some(t) = &self.torque_limit {
            t.window.check("torque_limit.window")?;
            if !(0.0..=1.0).contains(&t.scale) {
                return Err(Error::InvalidParameter {
                    name: "torque_limit.scale",
                    value: t.scale.to_string(),
                    reason: "a fraction of the effort limits, in [0, 1]".into(),
                });
            }
        }
        if let Some(s) = self.grasp_slip_after_s {
            if !(s.is_finite() && s >= 0.0) {
                return Err(Error::InvalidParameter {
                    name: "grasp_slip_after_s",
                    value: s.to_string(),
                    reason: "must be finite and >= 0 s".into(),
                });
            }
        }
        Ok(())
    }
}

/// What kind of fault was injected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// A pose reading was missing (the last one was repeated).
    SensorDropout,
    /// A latency spike started.
    LatencySpike,
    /// The torque limits dropped.
    TorqueLimit,
    /// At least one joint's torque saturated at the reduced limit this tick.
    TorqueSaturated,
    /// The held object slipped from the grasp.
    GraspSlip,
}

/// One injected fault.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultEvent {
    /// Control tick (0-based) in which it happened.
    pub tick: u64,
    /// Its time, s since the episode's reset.
    pub time_s: f64,
    /// What happened.
    pub kind: FaultKind,
}

/// The per-episode fault log.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct FaultLog {
    pub(crate) events: Vec<FaultEvent>,
    pub(crate) dropped: u64,
}

impl FaultLog {
    pub(crate) fn with_capacity() -> Self {
        Self {
            events: Vec::with_capacity(MAX_FAULT_EVENTS),
            dropped: 0,
        }
    }

    pub(crate) fn clear(&mut self) {
        self.events.clear();
        self.dropped = 0;
    }

    /// Logs an event without allocating (the buffer is preallocated).
    pub(crate) fn push(&mut self, tick: u64, time_s: f64, kind: FaultKind) {
        if self.events.len() < MAX_FAULT_EVENTS {
            self.events.push(FaultEvent { tick, time_s, kind });
        } else {
            self.dropped += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_plan_is_valid_and_bad_plans_are_refused() {
        assert!(FaultPlan::default().is_empty());
        FaultPlan::standard().check().unwrap();
        let bad = [
            FaultPlan {
                dropout_prob: 1.5,
                ..Default::default()
            },
            FaultPlan {
                dropout: Some(Window {
                    start_s: -1.0,
                    duration_s: 1.0,
                }),
                ..Default::default()
            },
            FaultPlan {
                latency_spike: Some(LatencySpike {
                    window: Window {
                        start_s: 0.0,
                        duration_s: 1.0,
                    },
                    extra_s: f64::NAN,
                }),
                ..Default::default()
            },
            FaultPlan {
                torque_limit: Some(TorqueLimit {
                    window: Window {
                        start_s: 0.0,
                        duration_s: f64::INFINITY,
                    },
                    scale: 0.5,
                }),
                ..Default::default()
            },
            FaultPlan {
                grasp_slip_after_s: Some(-0.1),
                ..Default::default()
            },
        ];
        for p in bad {
            assert!(p.check().is_err(), "{p:?}");
        }
    }

    #[test]
    fn log_is_bounded() {
        let mut log = FaultLog::with_capacity();
        for i in 0..(MAX_FAULT_EVENTS as u64 + 10) {
            log.push(i, 0.0, FaultKind::SensorDropout);
        }
        assert_eq!(log.events.len(), MAX_FAULT_EVENTS);
        assert_eq!(log.dropped, 10);
    }
}
