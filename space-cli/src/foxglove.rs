//! `space eval --record N`: the first N rollouts as an MCAP file that
//! Foxglove's 3D panel shows with no set-up (open `rollouts.mcap`, add a 3D
//! panel, fixed frame `base`).
//!
//! Three topics, every message JSON (message encoding `json`) with a JSON
//! Schema (schema encoding `jsonschema`) named as Foxglove names its
//! well-known schemas, written here after the field names and types
//! Foxglove publishes:
//!
//! - `/tf`: [`FRAME_TRANSFORM`] — per tick, `base` → `link1` … `linkN`
//!   (each link's true pose in the base frame, so every frame chains to
//!   `base` in one step) and `base` → `tcp` (the measured TCP, what the
//!   policy observes).
//! - `/scene`: [`SCENE_UPDATE`] — per tick, in frame `base`: the table, each
//!   object and fixture as a cube, the fingers, the arm as a line through
//!   the link origins, and every [`PATH_EVERY_TICKS`] ticks (and at the
//!   end) the TCP path so far. Entity ids are stable (`table`, `object0`,
//!   `fixture0`, `fingers`, `arm`, `tcp_path`), so each update replaces the
//!   last.
//! - `/annotations`: [`LOG`] — each rollout's start (index, layout, seed) at
//!   INFO and its end: success at INFO, failure (time limit or the fault)
//!   at WARNING.
//!
//! Rollouts follow each other on one timeline: the first starts at 0, each
//! later one [`ROLLOUT_GAP_NS`] after the previous one's last tick; the
//! timestamp inside a message is its log time.
//!
//! A live view (Foxglove's WebSocket protocol) is not implemented.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use anyhow::{Context, Result};
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::{json, Value};
use space_core::dataset::EPISODE_GAP_NS;
use space_core::Pose;
use space_sim::tasks::rollout::{RolloutEnd, RolloutOutcome, SceneFrame, SceneTrace};

use crate::engine::EvalOutcome;

/// The file name of the recording beside results.json.
pub const ROLLOUTS_MCAP: &str = "rollouts.mcap";
/// Schema name of `/tf`'s messages.
pub const FRAME_TRANSFORM: &str = "foxglove.FrameTransform";
/// Schema name of `/scene`'s messages.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Schema name of `/annotations`' messages.
pub const LOG: &str = "foxglove.Log";
/// The frame every transform and entity is given in: the robot base.
pub const BASE_FRAME: &str = "base";
/// Log-time gap between one rollout's last tick and the next one's start,
/// ns (the datasets' [`EPISODE_GAP_NS`]: 1 s).
pub const ROLLOUT_GAP_NS: u64 = EPISODE_GAP_NS;
/// The TCP path line is sent every this many ticks (and at the end), to
/// keep the file small.
pub const PATH_EVERY_TICKS: usize = 5;

/// Foxglove's INFO log level.
const LEVEL_INFO: u8 = 2;
/// Foxglove's WARNING log level.
const LEVEL_WARNING: u8 = 3;
/// Foxglove's LINE_STRIP line type.
const LINE_STRIP: u8 = 0;
/// The drawn fingers' edge lengths (x across the pad, y its thickness, z
/// along the finger), m: a picture, not the simulated pads.
const FINGER_SIZE_M: [f64; 3] = [0.02, 0.01, 0.04];

// ---------------------------------------------------------------- schemas

/// An object schema with `properties` and `required` (every property).
fn object(title: Option<&str>, description: &str, properties: Vec<(&str, Value)>) -> Value {
    let required: Vec<&str> = properties.iter().map(|(k, _)| *k).collect();
    let properties: serde_json::Map<String, Value> = properties
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    let mut v = json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": required,
    });
    if let Some(t) = title {
        v["title"] = json!(t);
    }
    v
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn boolean(description: &str) -> Value {
    json!({"type": "boolean", "description": description})
}

fn array(items: Value, description: &str) -> Value {
    json!({"type": "array", "items": items, "description": description})
}

/// A `time` (`sec`, `nsec`, both non-negative integers).
fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
    })
}

/// A `duration` (`sec` any integer, `nsec` non-negative).
fn duration(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "duration",
        "description": description,
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
    })
}

fn vector3(title: &str, description: &str) -> Value {
    object(
        Some(title),
        description,
        vec![
            ("x", number("x component")),
            ("y", number("y component")),
            ("z", number("z component")),
        ],
    )
}

fn quaternion(description: &str) -> Value {
    object(
        Some("foxglove.Quaternion"),
        description,
        vec![
            ("x", number("x value")),
            ("y", number("y value")),
            ("z", number("z value")),
            ("w", number("w value")),
        ],
    )
}

fn pose(description: &str) -> Value {
    object(
        Some("foxglove.Pose"),
        description,
        vec![
            (
                "position",
                vector3("foxglove.Vector3", "Point denoting position in 3D space"),
            ),
            (
                "orientation",
                quaternion("Quaternion denoting orientation in 3D space"),
            ),
        ],
    )
}

fn color(description: &str) -> Value {
    object(
        Some("foxglove.Color"),
        description,
        vec![
            ("r", number("Red value between 0 and 1")),
            ("g", number("Green value between 0 and 1")),
            ("b", number("Blue value between 0 and 1")),
            ("a", number("Alpha value between 0 and 1")),
        ],
    )
}

/// An enumeration of integer constants `(title, value)`.
fn one_of(title: &str, description: &str, values: &[(&str, u8)]) -> Value {
    json!({
        "title": title,
        "description": description,
        "oneOf": values
            .iter()
            .map(|(t, v)| json!({"title": t, "const": v}))
            .collect::<Vec<_>>(),
    })
}

fn with_title(mut schema: Value, title: &str) -> Value {
    schema["title"] = json!(title);
    schema
}

/// The JSON Schema of [`FRAME_TRANSFORM`]: `timestamp`, `parent_frame_id`,
/// `child_frame_id`, `translation` {x, y, z}, `rotation` {x, y, z, w}.
pub fn frame_transform_schema() -> String {
    with_title(
        object(
            None,
            "A transform between two reference frames in 3D space: the pose of the child frame in the parent frame",
            vec![
                ("timestamp", time("Timestamp of transform")),
                ("parent_frame_id", string("Name of the parent frame")),
                ("child_frame_id", string("Name of the child frame")),
                (
                    "translation",
                    vector3(
                        "foxglove.Vector3",
                        "Position of the child frame's origin in the parent frame",
                    ),
                ),
                (
                    "rotation",
                    quaternion("Orientation of the child frame in the parent frame"),
                ),
            ],
        ),
        FRAME_TRANSFORM,
    )
    .to_string()
}

/// The JSON Schema of [`SCENE_UPDATE`]: `deletions` and `entities`, each
/// entity with its primitives (arrows, cubes, spheres, cylinders, lines,
/// triangles, texts, models).
pub fn scene_update_schema() -> String {
    let point3 = || vector3("foxglove.Point3", "A point in 3D space");
    let arrow = object(
        Some("foxglove.ArrowPrimitive"),
        "A primitive representing an arrow",
        vec![
            (
                "pose",
                pose("Position of the arrow's tail and orientation of the arrow"),
            ),
            ("shaft_length", number("Length of the arrow shaft")),
            ("shaft_diameter", number("Diameter of the arrow shaft")),
            ("head_length", number("Length of the arrow head")),
            ("head_diameter", number("Diameter of the arrow head")),
            ("color", color("Color of the arrow")),
        ],
    );
    let cube = object(
        Some("foxglove.CubePrimitive"),
        "A primitive representing a cube or rectangular prism",
        vec![
            (
                "pose",
                pose("Position of the center of the cube and orientation of the cube"),
            ),
            (
                "size",
                vector3("foxglove.Vector3", "Size of the cube along each axis"),
            ),
            ("color", color("Color of the cube")),
        ],
    );
    let sphere = object(
        Some("foxglove.SpherePrimitive"),
        "A primitive representing a sphere or ellipsoid",
        vec![
            (
                "pose",
                pose("Position of the center of the sphere and orientation of the sphere"),
            ),
            (
                "size",
                vector3(
                    "foxglove.Vector3",
                    "Size (diameter) of the sphere along each axis",
                ),
            ),
            ("color", color("Color of the sphere")),
        ],
    );
    let cylinder = object(
        Some("foxglove.CylinderPrimitive"),
        "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
        vec![
            (
                "pose",
                pose("Position of the center of the cylinder and orientation of the cylinder"),
            ),
            (
                "size",
                vector3("foxglove.Vector3", "Size of the cylinder's bounding box"),
            ),
            (
                "bottom_scale",
                number(
                    "0-1, ratio of the diameter of the cylinder's bottom face to the bounding box",
                ),
            ),
            (
                "top_scale",
                number("0-1, ratio of the diameter of the cylinder's top face to the bounding box"),
            ),
            ("color", color("Color of the cylinder")),
        ],
    );
    let indices = || {
        array(
            json!({"type": "integer", "minimum": 0}),
            "Indices into the `points` and `colors` arrays (empty: no indexing)",
        )
    };
    let line = object(
        Some("foxglove.LinePrimitive"),
        "A primitive representing a series of points connected by lines",
        vec![
            (
                "type",
                one_of(
                    "foxglove.LineType",
                    "Drawing primitive to use for lines",
                    &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)],
                ),
            ),
            ("pose", pose("Origin of lines relative to reference frame")),
            ("thickness", number("Line thickness")),
            (
                "scale_invariant",
                boolean("Whether `thickness` is in screen pixels (true) or in world units (false)"),
            ),
            ("points", array(point3(), "Points along the line")),
            (
                "color",
                color("Solid color to use for the whole line (ignored if `colors` is non-empty)"),
            ),
            (
                "colors",
                array(
                    color("A color in RGBA format"),
                    "Per-point colors (empty, or one per point)",
                ),
            ),
            ("indices", indices()),
        ],
    );
    let triangles = object(
        Some("foxglove.TriangleListPrimitive"),
        "A primitive representing a set of triangles or a surface tiled by triangles",
        vec![
            (
                "pose",
                pose("Origin of triangles relative to reference frame"),
            ),
            (
                "points",
                array(
                    point3(),
                    "Vertices to use for triangles, interpreted as a list of triples",
                ),
            ),
            (
                "color",
                color("Solid color to use for the whole shape (ignored if `colors` is non-empty)"),
            ),
            (
                "colors",
                array(
                    color("A color in RGBA format"),
                    "Per-vertex colors (empty, or one per point)",
                ),
            ),
            ("indices", indices()),
        ],
    );
    let text = object(
        Some("foxglove.TextPrimitive"),
        "A primitive representing a text label",
        vec![
            (
                "pose",
                pose("Position of the center of the text box and orientation of the text"),
            ),
            (
                "billboard",
                boolean("Whether the text always faces the camera (true)"),
            ),
            (
                "font_size",
                number("Font size (height of one line of text)"),
            ),
            (
                "scale_invariant",
                boolean("Whether `font_size` is in screen pixels (true) or in world units (false)"),
            ),
            ("color", color("Color of the text")),
            ("text", string("Text")),
        ],
    );
    let model = object(
        Some("foxglove.ModelPrimitive"),
        "A primitive representing a 3D model file loaded from an external URL or embedded data",
        vec![
            ("pose", pose("Origin of model relative to reference frame")),
            (
                "scale",
                vector3(
                    "foxglove.Vector3",
                    "Scale factor to apply to the model along each axis",
                ),
            ),
            (
                "color",
                color("Solid color to use for the whole model if `override_color` is true"),
            ),
            (
                "override_color",
                boolean("Whether to use `color` instead of the model's materials"),
            ),
            (
                "url",
                string("URL pointing to model file (one of `url` or `data`)"),
            ),
            (
                "media_type",
                string("Media type of embedded model (e.g. `model/gltf-binary`)"),
            ),
            (
                "data",
                json!({"type": "string", "contentEncoding": "base64", "description": "Embedded model"}),
            ),
        ],
    );
    let key_value = object(
        Some("foxglove.KeyValuePair"),
        "A key with its associated value",
        vec![("key", string("Key")), ("value", string("Value"))],
    );
    let entity = object(
        Some("foxglove.SceneEntity"),
        "A visual element in a 3D scene, made of primitives sharing one frame of reference",
        vec![
            ("timestamp", time("Timestamp of the entity")),
            ("frame_id", string("Frame of reference")),
            ("id", string("Identifier of the entity: it replaces any prior entity on the same topic with the same `id`")),
            ("lifetime", duration("Time after `timestamp` after which the entity is removed; zero: until replaced or deleted")),
            ("frame_locked", boolean("Whether the entity follows `frame_id` as it moves relative to the fixed frame (true)")),
            ("metadata", array(key_value, "Additional user-provided metadata (unique keys)")),
            ("arrows", array(arrow, "Arrow primitives")),
            ("cubes", array(cube, "Cube primitives")),
            ("spheres", array(sphere, "Sphere primitives")),
            ("cylinders", array(cylinder, "Cylinder primitives")),
            ("lines", array(line, "Line primitives")),
            ("triangles", array(triangles, "Triangle list primitives")),
            ("texts", array(text, "Text primitives")),
            ("models", array(model, "Model primitives")),
        ],
    );
    let deletion = object(
        Some("foxglove.SceneEntityDeletion"),
        "Command to remove previously published entities",
        vec![
            (
                "timestamp",
                time("Only matching entities earlier than this are deleted"),
            ),
            (
                "type",
                one_of(
                    "foxglove.SceneEntityDeletionType",
                    "Type of deletion action to perform",
                    &[("MATCHING_ID", 0), ("ALL", 1)],
                ),
            ),
            (
                "id",
                string("Identifier which must match if `type` is `MATCHING_ID`"),
            ),
        ],
    );
    with_title(
        object(
            None,
            "An update to the entities displayed in a 3D scene",
            vec![
                ("deletions", array(deletion, "Scene entities to delete")),
                (
                    "entities",
                    array(entity, "Scene entities to add or replace"),
                ),
            ],
        ),
        SCENE_UPDATE,
    )
    .to_string()
}

/// The JSON Schema of [`LOG`]: `timestamp`, `level` (0 unknown … 5
/// fatal), `message`, `name`, `file`, `line`.
pub fn log_schema() -> String {
    with_title(
        object(
            None,
            "A log message",
            vec![
                ("timestamp", time("Timestamp of log message")),
                (
                    "level",
                    one_of(
                        "foxglove.LogLevel",
                        "Log level",
                        &[
                            ("UNKNOWN", 0),
                            ("DEBUG", 1),
                            ("INFO", 2),
                            ("WARNING", 3),
                            ("ERROR", 4),
                            ("FATAL", 5),
                        ],
                    ),
                ),
                ("message", string("Log message")),
                ("name", string("Process or node name")),
                ("file", string("Filename")),
                (
                    "line",
                    json!({"type": "integer", "minimum": 0, "description": "Line number in the file"}),
                ),
            ],
        ),
        LOG,
    )
    .to_string()
}

// --------------------------------------------------------------- messages

/// A Foxglove `time` of `ns` nanoseconds.
fn stamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn xyz(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn xyzw(q: &UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}

fn pose_json(p: &Pose) -> Value {
    json!({"position": xyz(&p.position), "orientation": xyzw(&p.rotation)})
}

fn rgba(c: [f64; 4]) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}

fn transform(ns: u64, child: &str, p: &Pose) -> Value {
    json!({
        "timestamp": stamp(ns),
        "parent_frame_id": BASE_FRAME,
        "child_frame_id": child,
        "translation": xyz(&p.position),
        "rotation": xyzw(&p.rotation),
    })
}

fn cube(p: &Pose, size: &Vector3<f64>, color: [f64; 4]) -> Value {
    json!({"pose": pose_json(p), "size": xyz(size), "color": rgba(color)})
}

fn line_strip(points: &[Vector3<f64>], thickness_m: f64, color: [f64; 4]) -> Value {
    json!({
        "type": LINE_STRIP,
        "pose": pose_json(&Pose::identity()),
        "thickness": thickness_m,
        "scale_invariant": false,
        "points": points.iter().map(xyz).collect::<Vec<_>>(),
        "color": rgba(color),
        "colors": [],
        "indices": [],
    })
}

/// A scene entity in the base frame with `cubes` and `lines`, every other
/// primitive list empty.
fn entity(ns: u64, id: &str, cubes: Vec<Value>, lines: Vec<Value>) -> Value {
    json!({
        "timestamp": stamp(ns),
        "frame_id": BASE_FRAME,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": false,
        "metadata": [],
        "arrows": [],
        "cubes": cubes,
        "spheres": [],
        "cylinders": [],
        "lines": lines,
        "triangles": [],
        "texts": [],
        "models": [],
    })
}

fn log(ns: u64, level: u8, message: String) -> Value {
    json!({
        "timestamp": stamp(ns),
        "level": level,
        "message": message,
        "name": "space eval",
        "file": "",
        "line": 0,
    })
}

const TABLE_RGBA: [f64; 4] = [0.62, 0.52, 0.42, 1.0];
const OBJECT_RGBA: [f64; 4] = [1.0, 0.55, 0.1, 1.0];
const FIXTURE_RGBA: [f64; 4] = [0.35, 0.55, 0.85, 0.7];
const FINGER_RGBA: [f64; 4] = [0.2, 0.2, 0.2, 1.0];
const ARM_RGBA: [f64; 4] = [0.8, 0.8, 0.85, 1.0];
const SUCCESS_RGBA: [f64; 4] = [0.1, 0.75, 0.2, 1.0];
const FAILURE_RGBA: [f64; 4] = [0.85, 0.15, 0.15, 1.0];

/// The scene entities of `frame` (with the TCP path up to it when
/// `path` is given).
fn scene_entities(
    ns: u64,
    trace: &SceneTrace,
    frame: &SceneFrame,
    path: Option<(&[Vector3<f64>], [f64; 4])>,
) -> Vec<Value> {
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
    if let Some((points, color)) = path {
        out.push(entity(
            ns,
            "tcp_path",
            vec![],
            vec![line_strip(points, 0.004, color)],
        ));
    }
    out
}

/// How rollout `o` ended, for its last annotation.
fn end_message(index: usize, o: &RolloutOutcome) -> (u8, String) {
    match &o.end {
        RolloutEnd::Success => (
            LEVEL_INFO,
            format!(
                "rollout {index}: success{}",
                o.completion_time_s
                    .map(|t| format!(" at {t:.2} s"))
                    .unwrap_or_default()
            ),
        ),
        RolloutEnd::TimeLimit => (
            LEVEL_WARNING,
            format!("rollout {index}: failure (time limit)"),
        ),
        RolloutEnd::Fault { reason } => (
            LEVEL_WARNING,
            format!("rollout {index}: failure (fault: {reason})"),
        ),
    }
}

/// The nanoseconds of `s` seconds (≥ 0).
fn ns_of(s: f64) -> u64 {
    (s.max(0.0) * 1e9).round() as u64
}

/// The MCAP bytes of the rollouts of `outcome` that carry a scene trace,
/// in rollout order (see the [module docs](self)).
pub fn rollouts_mcap(outcome: &EvalOutcome) -> Result<Vec<u8>> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(Cursor::new(Vec::new()))?;
    let none = BTreeMap::new();
    let tf_schema = w.add_schema(
        FRAME_TRANSFORM,
        "jsonschema",
        frame_transform_schema().as_bytes(),
    )?;
    let scene_schema =
        w.add_schema(SCENE_UPDATE, "jsonschema", scene_update_schema().as_bytes())?;
    let log_schema_id = w.add_schema(LOG, "jsonschema", log_schema().as_bytes())?;
    let tf = w.add_channel(tf_schema, "/tf", "json", &none)?;
    let scene = w.add_channel(scene_schema, "/scene", "json", &none)?;
    let notes = w.add_channel(log_schema_id, "/annotations", "json", &none)?;
    let mut sequence = 0u32;
    let mut put = |w: &mut mcap::Writer<Cursor<Vec<u8>>>, channel: u16, ns: u64, msg: &Value| {
        sequence = sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence,
            log_time: ns,
            publish_time: ns,
        };
        w.write_to_known_channel(&header, msg.to_string().as_bytes())
    };
    let mut start_ns = 0u64;
    for (&index, o) in outcome.indices.iter().zip(&outcome.outcomes) {
        let Some(trace) = &o.scene_trace else {
            continue;
        };
        let Some(last) = trace.frames.last() else {
            continue;
        };
        let layout = o.layout.map_or_else(|| "-".to_string(), |l| l.to_string());
        put(
            &mut w,
            notes,
            start_ns,
            &log(
                start_ns,
                LEVEL_INFO,
                format!("rollout {index}: layout {layout}, seed {}", o.seed),
            ),
        )?;
        let path_rgba = if o.success {
            SUCCESS_RGBA
        } else {
            FAILURE_RGBA
        };
        let mut path: Vec<Vector3<f64>> = Vec::with_capacity(trace.frames.len());
        let n = trace.frames.len();
        for (k, f) in trace.frames.iter().enumerate() {
            let ns = start_ns + ns_of(f.elapsed_s);
            for (i, p) in f.link_poses.iter().enumerate() {
                let child = format!("link{}", i + 1);
                put(&mut w, tf, ns, &transform(ns, &child, p))?;
            }
            put(&mut w, tf, ns, &transform(ns, "tcp", &f.tcp))?;
            path.push(f.tcp.position);
            let with_path =
                (k % PATH_EVERY_TICKS == 0 || k + 1 == n).then_some((path.as_slice(), path_rgba));
            let update = json!({
                "deletions": [],
                "entities": scene_entities(ns, trace, f, with_path),
            });
            put(&mut w, scene, ns, &update)?;
        }
        let end_ns = start_ns + ns_of(last.elapsed_s);
        let (level, message) = end_message(index, o);
        put(&mut w, notes, end_ns, &log(end_ns, level, message))?;
        start_ns = end_ns + ROLLOUT_GAP_NS;
    }
    w.finish()?;
    let bytes = w.into_inner().into_inner();
    Ok(bytes)
}

/// Write [`rollouts_mcap`] of `outcome` to `path` atomically (a temporary
/// file renamed over it).
pub fn write_rollouts(path: &Path, outcome: &EvalOutcome) -> Result<()> {
    let bytes = rollouts_mcap(outcome)?;
    space_core::util::write_atomic(path, &bytes)
        .with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn required(schema: &Value) -> Vec<&str> {
        schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect()
    }

    #[test]
    fn the_schemas_are_json_and_name_their_required_fields() {
        let tf: Value = serde_json::from_str(&frame_transform_schema()).unwrap();
        assert_eq!(tf["title"], FRAME_TRANSFORM);
        assert_eq!(
            required(&tf),
            [
                "timestamp",
                "parent_frame_id",
                "child_frame_id",
                "translation",
                "rotation"
            ]
        );
        assert_eq!(
            required(&tf["properties"]["rotation"]),
            ["x", "y", "z", "w"]
        );
        assert_eq!(
            tf["properties"]["timestamp"]["properties"]["nsec"]["maximum"],
            999_999_999
        );

        let scene: Value = serde_json::from_str(&scene_update_schema()).unwrap();
        assert_eq!(scene["title"], SCENE_UPDATE);
        assert_eq!(required(&scene), ["deletions", "entities"]);
        let entity = &scene["properties"]["entities"]["items"];
        assert_eq!(entity["title"], "foxglove.SceneEntity");
        assert_eq!(
            required(entity),
            [
                "timestamp",
                "frame_id",
                "id",
                "lifetime",
                "frame_locked",
                "metadata",
                "arrows",
                "cubes",
                "spheres",
                "cylinders",
                "lines",
                "triangles",
                "texts",
                "models"
            ]
        );
        let cube = &entity["properties"]["cubes"]["items"];
        assert_eq!(required(cube), ["pose", "size", "color"]);
        let line = &entity["properties"]["lines"]["items"];
        assert_eq!(
            required(line),
            [
                "type",
                "pose",
                "thickness",
                "scale_invariant",
                "points",
                "color",
                "colors",
                "indices"
            ]
        );
        assert_eq!(
            line["properties"]["type"]["oneOf"][0]["title"],
            "LINE_STRIP"
        );
        assert_eq!(line["properties"]["type"]["oneOf"][0]["const"], 0);

        let log: Value = serde_json::from_str(&log_schema()).unwrap();
        assert_eq!(log["title"], LOG);
        assert_eq!(
            required(&log),
            ["timestamp", "level", "message", "name", "file", "line"]
        );
        assert_eq!(log["properties"]["level"]["oneOf"][3]["title"], "WARNING");
        assert_eq!(log["properties"]["level"]["oneOf"][3]["const"], 3);
    }

    /// Every message the writer builds has the fields its schema requires.
    #[test]
    fn messages_carry_their_schemas_required_fields() {
        let check = |schema: &str, msg: &Value| {
            let s: Value = serde_json::from_str(schema).unwrap();
            for k in required(&s) {
                assert!(msg.get(k).is_some(), "{k} missing in {msg}");
            }
        };
        check(
            &frame_transform_schema(),
            &transform(1_500_000_000, "tcp", &Pose::identity()),
        );
        check(&log_schema(), &log(3, LEVEL_INFO, "x".into()));
        let e = entity(
            7,
            "table",
            vec![],
            vec![line_strip(&[Vector3::zeros()], 0.01, ARM_RGBA)],
        );
        let s: Value = serde_json::from_str(&scene_update_schema()).unwrap();
        for k in required(&s["properties"]["entities"]["items"]) {
            assert!(e.get(k).is_some(), "{k} missing");
        }
        let line = &e["lines"][0];
        let ls = &s["properties"]["entities"]["items"]["properties"]["lines"]["items"];
        for k in required(ls) {
            assert!(line.get(k).is_some(), "{k} missing");
        }
        assert_eq!(stamp(1_500_000_000), json!({"sec": 1, "nsec": 500_000_000}));
    }
}
