//! Foxglove views of rollouts, written with Foxglove's own SDK (the
//! `foxglove` crate): `space eval --record N` writes the first N rollouts
//! to `rollouts.mcap` (open it in Foxglove, add a 3D panel, fixed frame
//! `base`), and `space eval --live` streams the rollouts to a Foxglove app
//! over a local WebSocket while they run ([`crate::live`]). Both go through
//! one [`Streamer`], so the file and the live view carry the same messages.
//!
//! Three topics, every message protobuf with its schema embedded (the
//! schemas Foxglove publishes, as the SDK ships them):
//!
//! - [`TF_TOPIC`] `/tf`: `foxglove.FrameTransform` — per tick, `base` →
//!   `link1` … `linkN` (each link's true pose in the base frame, so every
//!   frame chains to `base` in one step) and `base` → `tcp` (the measured
//!   TCP, what the policy observes).
//! - [`SCENE_TOPIC`] `/scene`: `foxglove.SceneUpdate` — per tick, in frame
//!   `base`: the table, each object and fixture as a cube, the fingers, the
//!   arm as a line through the link origins, the policy's newest chunk as
//!   a blue line (`plan`: the TCP path it predicts or commands, see
//!   [`SceneFrame::plan`]; not in a recording of demonstrations), and every
//!   [`PATH_EVERY_TICKS`] ticks the TCP path so far (grey while the
//!   rollout runs; at its end the whole path once more, green for a
//!   success, red for a failure). Entity ids are stable (`table`,
//!   `object0`, `fixture0`, `fingers`, `arm`, `plan`, `tcp_path`), so each update
//!   replaces the last.
//! - [`NOTES_TOPIC`] `/annotations`: `foxglove.Log` — each rollout's start
//!   (index, layout, seed) at INFO and its end: success at INFO, failure
//!   (time limit or the fault) at WARNING.
//!
//! Rollouts follow each other on one timeline: the first starts at the
//! streamer's origin (0 in a file, the wall clock in a live view), each
//! later one [`ROLLOUT_GAP_NS`] after the previous one's last tick; the
//! timestamp inside a message is its log time.

use std::io::Cursor;
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context as _, Result};
use foxglove::schemas::{
    line_primitive, log, Color, CubePrimitive, FrameTransform, LinePrimitive, Log, Point3,
    Pose as FgPose, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3 as FgVector3,
};
use foxglove::{Channel, Context};
use nalgebra::{UnitQuaternion, Vector3};
use space_core::dataset::EPISODE_GAP_NS;
use space_core::Pose;
use space_sim::tasks::rollout::{RolloutEnd, RolloutOutcome, SceneFrame, SceneTrace};

use crate::engine::EvalOutcome;

/// The file name of `space eval --record`'s recording.
pub const ROLLOUTS_MCAP: &str = "rollouts.mcap";
/// The topic of the link and TCP frames (`foxglove.FrameTransform`).
pub const TF_TOPIC: &str = "/tf";
/// The topic of the scene (`foxglove.SceneUpdate`).
pub const SCENE_TOPIC: &str = "/scene";
/// The topic of each rollout's start and end (`foxglove.Log`).
pub const NOTES_TOPIC: &str = "/annotations";
/// The fixed frame every pose is given in.
pub const BASE_FRAME: &str = "base";
/// Time between one rollout's last tick and the next one's start, ns (as
/// between a dataset's episodes).
pub const ROLLOUT_GAP_NS: u64 = EPISODE_GAP_NS;
/// The TCP path is drawn every this many ticks (it grows with the rollout,
/// so drawing it every tick would make the file quadratic in its length).
pub const PATH_EVERY_TICKS: usize = 5;

/// Finger boxes drawn either side of the TCP, full edge lengths, m.
const FINGER_SIZE_M: [f64; 3] = [0.02, 0.01, 0.04];

const TABLE_RGBA: [f64; 4] = [0.62, 0.52, 0.42, 1.0];
const OBJECT_RGBA: [f64; 4] = [1.0, 0.55, 0.1, 1.0];
const FIXTURE_RGBA: [f64; 4] = [0.35, 0.55, 0.85, 0.7];
const FINGER_RGBA: [f64; 4] = [0.2, 0.2, 0.2, 1.0];
const ARM_RGBA: [f64; 4] = [0.8, 0.8, 0.85, 1.0];
const RUNNING_RGBA: [f64; 4] = [0.5, 0.5, 0.5, 1.0];
const PLAN_RGBA: [f64; 4] = [0.2, 0.4, 1.0, 1.0];
const SUCCESS_RGBA: [f64; 4] = [0.1, 0.75, 0.2, 1.0];
const FAILURE_RGBA: [f64; 4] = [0.85, 0.15, 0.15, 1.0];

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn vector(v: &Vector3<f64>) -> FgVector3 {
    FgVector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn pose(p: &Pose) -> FgPose {
    FgPose {
        position: Some(vector(&p.position)),
        orientation: Some(quaternion(&p.rotation)),
    }
}

fn color(c: [f64; 4]) -> Color {
    Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    }
}

fn transform(ns: u64, child: &str, p: &Pose) -> FrameTransform {
    FrameTransform {
        timestamp: Some(stamp(ns)),
        parent_frame_id: BASE_FRAME.into(),
        child_frame_id: child.into(),
        translation: Some(vector(&p.position)),
        rotation: Some(quaternion(&p.rotation)),
    }
}

fn cube(p: &Pose, size: &Vector3<f64>, rgba: [f64; 4]) -> CubePrimitive {
    CubePrimitive {
        pose: Some(pose(p)),
        size: Some(vector(size)),
        color: Some(color(rgba)),
    }
}

fn line_strip(points: &[Vector3<f64>], thickness_m: f64, rgba: [f64; 4]) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(pose(&Pose::identity())),
        thickness: thickness_m,
        scale_invariant: false,
        points: points
            .iter()
            .map(|p| Point3 {
                x: p.x,
                y: p.y,
                z: p.z,
            })
            .collect(),
        color: Some(color(rgba)),
        colors: vec![],
        indices: vec![],
    }
}

fn entity(ns: u64, id: &str, cubes: Vec<CubePrimitive>, lines: Vec<LinePrimitive>) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp(ns)),
        frame_id: BASE_FRAME.into(),
        id: id.into(),
        // zero: the entity stays until an update with its id replaces it
        lifetime: Some(foxglove::schemas::Duration::new(0, 0)),
        frame_locked: false,
        cubes,
        lines,
        ..Default::default()
    }
}

fn note(ns: u64, level: log::Level, message: String) -> Log {
    Log {
        timestamp: Some(stamp(ns)),
        level: level as i32,
        message,
        name: "space eval".into(),
        file: String::new(),
        line: 0,
    }
}

/// The TCP path entity.
fn path_entity(ns: u64, points: &[Vector3<f64>], rgba: [f64; 4]) -> SceneEntity {
    entity(
        ns,
        "tcp_path",
        vec![],
        vec![line_strip(points, 0.004, rgba)],
    )
}

/// The scene entities of `frame` (with the TCP path up to it when `path`
/// is given).
fn scene_entities(
    ns: u64,
    trace: &SceneTrace,
    frame: &SceneFrame,
    path: Option<&[Vector3<f64>]>,
) -> Vec<SceneEntity> {
    let mut out = Vec::new();
    if let Some(t) = &trace.table {
        // The table top box: its top face at `top_height` in the base frame.
        let centre = Pose::new(
            Vector3::new(t.center_xy.x, t.center_xy.y, t.top_height - t.size.z / 2.0),
            UnitQuaternion::identity(),
        );
        out.push(entity(
            ns,
            "table",
            vec![cube(&centre, &t.size, TABLE_RGBA)],
            vec![],
        ));
    }
    for (i, p) in frame.objects.iter().enumerate() {
        if let Some(Some(size)) = trace.object_sizes_m.get(i) {
            let id = format!("object{i}");
            out.push(entity(ns, &id, vec![cube(p, size, OBJECT_RGBA)], vec![]));
        }
    }
    for (i, p) in frame.fixtures.iter().enumerate() {
        if let Some(Some(size)) = trace.fixture_sizes_m.get(i) {
            let id = format!("fixture{i}");
            out.push(entity(ns, &id, vec![cube(p, size, FIXTURE_RGBA)], vec![]));
        }
    }
    // The fingers: two small boxes either side of the TCP along its y axis
    // (the fingers close along the TCP's y), their inner faces half the
    // finger opening from the TCP, centred on it along x and z — a picture
    // of the opening, not the simulated pad geometry.
    let size = Vector3::from(FINGER_SIZE_M);
    let fingers = [-1.0, 1.0]
        .iter()
        .map(|side| {
            let offset = Vector3::new(0.0, side * (frame.finger_width_m + size.y) / 2.0, 0.0);
            let p = Pose::new(
                frame.tcp.position + frame.tcp.rotation * offset,
                frame.tcp.rotation,
            );
            cube(&p, &size, FINGER_RGBA)
        })
        .collect();
    out.push(entity(ns, "fingers", fingers, vec![]));
    if !frame.link_poses.is_empty() {
        // The arm as a line: base origin, each link's origin, the TCP.
        let points: Vec<Vector3<f64>> = std::iter::once(Vector3::zeros())
            .chain(frame.link_poses.iter().map(|p| p.position))
            .chain(std::iter::once(frame.tcp.position))
            .collect();
        out.push(entity(
            ns,
            "arm",
            vec![],
            vec![line_strip(&points, 0.02, ARM_RGBA)],
        ));
    }
    if frame.plan.len() > 1 {
        out.push(entity(
            ns,
            "plan",
            vec![],
            vec![line_strip(&frame.plan, 0.006, PLAN_RGBA)],
        ));
    }
    if let Some(points) = path {
        out.push(path_entity(ns, points, RUNNING_RGBA));
    }
    out
}

/// How rollout `index` ended, for its last annotation.
fn end_message(index: usize, o: &RolloutOutcome) -> (log::Level, String) {
    match &o.end {
        RolloutEnd::Success => (
            log::Level::Info,
            format!(
                "rollout {index}: success{}",
                o.completion_time_s
                    .map(|t| format!(" at {t:.2} s"))
                    .unwrap_or_default()
            ),
        ),
        RolloutEnd::TimeLimit => (
            log::Level::Warning,
            format!("rollout {index}: failure (time limit)"),
        ),
        RolloutEnd::Fault { reason } => (
            log::Level::Warning,
            format!("rollout {index}: failure (fault: {reason})"),
        ),
    }
}

/// The nanoseconds of `s` seconds (≥ 0).
fn ns_of(s: f64) -> u64 {
    (s.max(0.0) * 1e9).round() as u64
}

/// Rollouts, one after another on one timeline, as Foxglove messages on
/// the three topics of a [`Context`] (see the [module docs](self)): the
/// one writer behind both the MCAP file and the live view. Call
/// [`begin`](Self::begin), then [`frame`](Self::frame) at the reset and
/// after every tick, then [`end`](Self::end).
pub struct Streamer {
    tf: Channel<FrameTransform>,
    scene: Channel<SceneUpdate>,
    notes: Channel<Log>,
    /// Log time of the current rollout's reset, ns.
    start_ns: u64,
    /// Log time of the next rollout's reset, ns.
    next_ns: u64,
    /// Log time of the last frame, ns.
    last_ns: u64,
    index: usize,
    frames: usize,
    path: Vec<Vector3<f64>>,
}

impl Streamer {
    /// A streamer on `ctx`'s topics whose first rollout starts at
    /// `origin_ns` (ns since the Unix epoch).
    pub fn new(ctx: &Arc<Context>, origin_ns: u64) -> Self {
        Self {
            tf: ctx.channel_builder(TF_TOPIC).build(),
            scene: ctx.channel_builder(SCENE_TOPIC).build(),
            notes: ctx.channel_builder(NOTES_TOPIC).build(),
            start_ns: origin_ns,
            next_ns: origin_ns,
            last_ns: origin_ns,
            index: 0,
            frames: 0,
            path: Vec::new(),
        }
    }

    /// Whether a sink (a file writer, a subscribed live client) takes any
    /// of the three topics.
    pub fn watched(&self) -> bool {
        self.tf.has_sinks() || self.scene.has_sinks() || self.notes.has_sinks()
    }

    /// Start the next rollout at `origin_ns` instead (before any rollout).
    pub fn set_origin(&mut self, origin_ns: u64) {
        self.start_ns = origin_ns;
        self.next_ns = origin_ns;
        self.last_ns = origin_ns;
    }

    /// Log time of the current rollout's reset, ns.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Rollout `index` starts (at evaluation layout `layout`, with `seed`).
    pub fn begin(&mut self, index: usize, layout: Option<usize>, seed: u64) {
        self.index = index;
        let layout = layout.map_or_else(|| "-".to_string(), |l| l.to_string());
        self.begin_with(format!("rollout {index}: layout {layout}, seed {seed}"));
    }

    /// An episode starts, announced by `message`.
    fn begin_with(&mut self, message: String) {
        self.start_ns = self.next_ns;
        self.last_ns = self.start_ns;
        self.frames = 0;
        self.path.clear();
        self.notes.log_with_time(
            &note(self.start_ns, log::Level::Info, message),
            self.start_ns,
        );
    }

    /// The scene of `trace`'s geometry at `frame`; returns its log time, ns.
    pub fn frame(&mut self, trace: &SceneTrace, frame: &SceneFrame) -> u64 {
        self.frame_at(trace, frame, ns_of(frame.elapsed_s))
    }

    /// [`frame`](Self::frame), logged `since_start_ns` after the episode's start.
    fn frame_at(&mut self, trace: &SceneTrace, frame: &SceneFrame, since_start_ns: u64) -> u64 {
        let ns = self.start_ns + since_start_ns;
        for (i, p) in frame.link_poses.iter().enumerate() {
            let child = format!("link{}", i + 1);
            self.tf.log_with_time(&transform(ns, &child, p), ns);
        }
        self.tf.log_with_time(&transform(ns, "tcp", &frame.tcp), ns);
        self.path.push(frame.tcp.position);
        let with_path = self
            .frames
            .is_multiple_of(PATH_EVERY_TICKS)
            .then_some(self.path.as_slice());
        let update = SceneUpdate {
            deletions: vec![],
            entities: scene_entities(ns, trace, frame, with_path),
        };
        self.scene.log_with_time(&update, ns);
        self.frames += 1;
        self.last_ns = ns;
        ns
    }

    /// The rollout ended with `outcome`: its whole path, coloured by the
    /// outcome, and the end note, at the last frame's time.
    pub fn end(&mut self, outcome: &RolloutOutcome) {
        let (level, message) = end_message(self.index, outcome);
        self.end_with(outcome.success, level, message);
    }

    /// The episode ended (successfully or not), noted with `message`.
    fn end_with(&mut self, success: bool, level: log::Level, message: String) {
        let ns = self.last_ns;
        let rgba = if success { SUCCESS_RGBA } else { FAILURE_RGBA };
        let update = SceneUpdate {
            deletions: vec![],
            entities: vec![path_entity(ns, &self.path, rgba)],
        };
        self.scene.log_with_time(&update, ns);
        self.notes.log_with_time(&note(ns, level, message), ns);
        self.next_ns = ns + ROLLOUT_GAP_NS;
    }
}

/// An MCAP file in memory holding what `fill` streams (its first episode
/// at log time 0).
fn mcap_bytes(fill: impl FnOnce(&mut Streamer) -> Result<()>) -> Result<Vec<u8>> {
    let ctx = Context::new();
    let writer = ctx
        .mcap_writer()
        .create(Cursor::new(Vec::new()))
        .context("cannot start the MCAP writer")?;
    fill(&mut Streamer::new(&ctx, 0))?;
    Ok(writer
        .close()
        .context("cannot finish the MCAP file")?
        .into_inner())
}

/// Write a view's `bytes` to `path` atomically (a temporary file renamed
/// over it).
pub fn write_view(path: &Path, bytes: &[u8]) -> Result<()> {
    space_core::util::write_atomic(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// The MCAP bytes of the rollouts of `outcome` that carry a scene trace,
/// in rollout order, the first starting at log time 0 (see the
/// [module docs](self)).
pub fn rollouts_mcap(outcome: &EvalOutcome) -> Result<Vec<u8>> {
    mcap_bytes(|streamer| {
        for (&index, o) in outcome.indices.iter().zip(&outcome.outcomes) {
            let Some(trace) = &o.scene_trace else {
                continue;
            };
            streamer.begin(index, o.layout, o.seed);
            for f in &trace.frames {
                streamer.frame(trace, f);
            }
            streamer.end(o);
        }
        Ok(())
    })
}

/// Write [`rollouts_mcap`] of `outcome` to `path` ([`write_view`]).
pub fn write_rollouts(path: &Path, outcome: &EvalOutcome) -> Result<()> {
    write_view(path, &rollouts_mcap(outcome)?)
}

/// The file name of `space record`'s view of its demonstrations.
pub const DEMOS_MCAP: &str = "demos.mcap";

/// The MCAP bytes of recorded demonstrations, as [`rollouts_mcap`] shows
/// rollouts: episode `k` of `episodes` with scene `scenes[k]`, each noted
/// by its episode id and seed, and at its end with its success. Frame `k`
/// of an episode is logged at its step `k`'s time, so the view and the
/// dataset (episodes.mcap) share one timeline and open together.
pub fn demos_mcap(
    episodes: &[space_core::dataset::Episode],
    scenes: &[SceneTrace],
) -> Result<Vec<u8>> {
    mcap_bytes(|streamer| {
        for (e, trace) in episodes.iter().zip(scenes) {
            let m = &e.meta;
            streamer.begin_with(format!("demo {}: seed {}", m.episode_id, m.seed));
            for (f, step) in trace.frames.iter().zip(&e.steps) {
                streamer.frame_at(trace, f, step.timestamp_ns);
            }
            let ok = m.success == Some(true);
            let (level, end) = if ok {
                (log::Level::Info, "success")
            } else {
                (log::Level::Warning, "failure (kept with --keep-failures)")
            };
            streamer.end_with(ok, level, format!("demo {}: {end}", m.episode_id));
        }
        Ok(())
    })
}

/// One episode (a rollout or a demonstration) of a view file.
struct ViewEpisode {
    /// The rollout index or episode id its start note names.
    key: u64,
    start_ns: u64,
    end_ns: u64,
    /// Topic, log time and payload of each message, in file order.
    msgs: Vec<(String, u64, Vec<u8>)>,
}

/// The id a start note names: the number after the first word
/// (`rollout 3: …`, `demo 17: …`).
fn note_key(message: &str) -> Option<u64> {
    let (head, _) = message.split_once(':')?;
    head.split_whitespace().nth(1)?.parse().ok()
}

fn view_episodes(bytes: &[u8]) -> Result<Vec<ViewEpisode>> {
    use foxglove::Decode;
    let mut out: Vec<ViewEpisode> = Vec::new();
    let mut open = false;
    for m in mcap::MessageStream::new(bytes).context("not an MCAP file")? {
        let m = m.context("a damaged MCAP message")?;
        let topic = m.channel.topic.clone();
        if topic == NOTES_TOPIC {
            let note =
                Log::decode(&m.data[..]).context("an annotation that is not a foxglove.Log")?;
            if !open {
                let key = note_key(&note.message)
                    .with_context(|| format!("a start note without an id: {:?}", note.message))?;
                out.push(ViewEpisode {
                    key,
                    start_ns: m.log_time,
                    end_ns: m.log_time,
                    msgs: Vec::new(),
                });
            }
            open = !open;
        }
        let ep = out
            .last_mut()
            .context("a message before the first episode's start note")?;
        ep.end_ns = ep.end_ns.max(m.log_time);
        ep.msgs.push((topic, m.log_time, m.data.into_owned()));
    }
    Ok(out)
}

/// Join views written by this module (the `demos.mcap` of `space record`
/// shards, the `rollouts.mcap` of `space eval` shards) into one: every
/// episode in the order of its id (the rollout index or episode id its
/// start note names), on one timeline as one run lays them out (the first
/// at 0, each [`ROLLOUT_GAP_NS`] after the previous one's last message),
/// the timestamps inside the messages moved with them. For a record, the
/// episode order and the gaps are the merged dataset's, so the two files
/// open together again. Fails on an id that appears twice.
pub fn join_views(files: &[Vec<u8>]) -> Result<Vec<u8>> {
    use foxglove::Decode;
    let mut episodes = Vec::new();
    for f in files {
        episodes.extend(view_episodes(f)?);
    }
    episodes.sort_by_key(|e| e.key);
    if let Some(w) = episodes.windows(2).find(|w| w[0].key == w[1].key) {
        anyhow::bail!(
            "episode {} is in two views: a shard was given twice, or the shards come from different runs",
            w[0].key
        );
    }
    mcap_bytes(|s| {
        let mut next_ns = 0u64;
        for e in &episodes {
            // every message of an episode is at or after its start note
            let shift = |ns: u64| ns - e.start_ns + next_ns;
            let shift_stamp = |t: &mut Option<Timestamp>| {
                if let Some(ts) = t {
                    *ts = stamp(shift(ts.total_nanos()));
                }
            };
            for (topic, ns, data) in &e.msgs {
                let at = shift(*ns);
                match topic.as_str() {
                    TF_TOPIC => {
                        let mut m =
                            FrameTransform::decode(&data[..]).context("a bad /tf message")?;
                        shift_stamp(&mut m.timestamp);
                        s.tf.log_with_time(&m, at);
                    }
                    SCENE_TOPIC => {
                        let mut m =
                            SceneUpdate::decode(&data[..]).context("a bad /scene message")?;
                        for x in &mut m.entities {
                            shift_stamp(&mut x.timestamp);
                        }
                        for x in &mut m.deletions {
                            shift_stamp(&mut x.timestamp);
                        }
                        s.scene.log_with_time(&m, at);
                    }
                    NOTES_TOPIC => {
                        let mut m = Log::decode(&data[..]).context("a bad /annotations message")?;
                        shift_stamp(&mut m.timestamp);
                        s.notes.log_with_time(&m, at);
                    }
                    t => anyhow::bail!("topic {t} is not one this module writes"),
                }
            }
            next_ns = shift(e.end_ns) + ROLLOUT_GAP_NS;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Encode;

    #[test]
    fn the_messages_carry_foxgloves_schema_names_and_the_log_time() {
        assert_eq!(
            FrameTransform::get_schema().unwrap().name,
            "foxglove.FrameTransform"
        );
        assert_eq!(
            SceneUpdate::get_schema().unwrap().name,
            "foxglove.SceneUpdate"
        );
        assert_eq!(Log::get_schema().unwrap().name, "foxglove.Log");
        assert_eq!(FrameTransform::get_message_encoding(), "protobuf");
        let t = stamp(1_500_000_007);
        assert_eq!((t.sec(), t.nsec()), (1, 500_000_007));
        let tf = transform(3, "tcp", &Pose::identity());
        assert_eq!(tf.parent_frame_id, BASE_FRAME);
        assert_eq!(tf.rotation.unwrap().w, 1.0);
        let l = line_strip(&[Vector3::zeros(), Vector3::x()], 0.01, ARM_RGBA);
        assert_eq!(l.r#type, 0, "LINE_STRIP");
        assert_eq!(l.points.len(), 2);
        assert_eq!(note(0, log::Level::Warning, "x".into()).level, 3);
    }
}
