//! The on-disk layout: topics, schema names and texts, and the hand-written
//! little-endian CDR encoders and decoders of the two binary channels.
//!
//! CDR here is XCDR1 little endian as ROS 2 writes it (`cdr` message encoding
//! in MCAP): a 4-byte encapsulation header `00 01 00 00`, then the fields in
//! schema order, each primitive aligned to its own size (8 for `float64` and
//! `uint64`) counted from the end of that header; a sequence is a `uint32`
//! element count followed by the elements (no padding when it is empty, as
//! Fast-CDR, `@foxglove/cdr` and Python's `mcap_ros2` agree); a string is a
//! `uint32` length that counts a terminating NUL, the bytes and the NUL.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::Step;
use crate::{Pose, Vec6};

/// Topic of the typed step channel (one message per control tick).
pub const STEP_TOPIC: &str = "/step";
/// Topic of the TCP pose channel in Foxglove's `PoseInFrame` layout.
pub const POSE_TOPIC: &str = "/tcp_pose";
/// Topic of the episode channel: one JSON message after each episode's steps,
/// carrying its metadata and step count (the "episode complete" marker).
pub const EPISODE_TOPIC: &str = "/episode";

/// Schema name of the step channel (`ros2msg` schema, `cdr` messages).
pub const STEP_SCHEMA_NAME: &str = "space_rs_msgs/msg/Step";
/// Schema name of the pose channel, the name Foxglove recognises for the 3-D panel.
pub const POSE_SCHEMA_NAME: &str = "foxglove_msgs/msg/PoseInFrame";
/// Schema name of the episode channel (`jsonschema` schema, `json` messages).
pub const EPISODE_SCHEMA_NAME: &str = "space_rs.Episode";
/// `frame_id` written on the pose channel: the robot base frame.
pub const BASE_FRAME_ID: &str = "base";

/// Version of this layout, written in every episode message and checked on read.
pub(crate) const FORMAT_VERSION: u32 = 1;

/// Separator between a `ros2msg` definition and each of its dependencies.
macro_rules! dep {
    ($name:literal) => {
        concat!(
            "================================================================================\n",
            "MSG: ",
            $name,
            "\n"
        )
    };
}

macro_rules! geometry_pose_deps {
    () => {
        concat!(
            dep!("geometry_msgs/Pose"),
            "geometry_msgs/Point position\n",
            "geometry_msgs/Quaternion orientation\n",
            dep!("geometry_msgs/Point"),
            "float64 x\n",
            "float64 y\n",
            "float64 z\n",
            dep!("geometry_msgs/Quaternion"),
            "float64 x\n",
            "float64 y\n",
            "float64 z\n",
            "float64 w\n",
        )
    };
}

/// The `ros2msg` schema of the step channel, with its dependencies
/// concatenated as rosbag2 writes them.
pub const STEP_SCHEMA: &str = concat!(
    "# One control tick of a space-rs episode. SI units; vectors in the robot base frame.\n",
    "# Episode this step belongs to; the /episode message with this id closes it.\n",
    "uint64 episode_id\n",
    "# Time the pose was sampled, just before the command was issued, ns.\n",
    "uint64 timestamp_ns\n",
    "# TCP pose in the robot base frame: position m, orientation unit quaternion.\n",
    "geometry_msgs/Pose tcp_to_base\n",
    "# Measured finger opening, m.\n",
    "float64 gripper_width\n",
    "# Commanded absolute gripper target in [0, 1]: 0 open, 1 closed.\n",
    "float64 gripper_target\n",
    "# Executed Cartesian delta command, base frame: [lin x y z (m), ang x y z (rad)],\n",
    "# the rotation part in the episode's rotation_convention. Empty when absent.\n",
    "float64[] command\n",
    "# Joint positions, rad, named by the episode's joint_names. Empty when absent.\n",
    "float64[] joint_positions\n",
    "# Task observations, named by the episode's task_obs_names.\n",
    "float64[] task_obs\n",
    geometry_pose_deps!(),
);

/// The `ros2msg` schema of the pose channel: Foxglove's
/// `foxglove_msgs/msg/PoseInFrame` with its dependencies.
pub const POSE_SCHEMA: &str = concat!(
    "# foxglove_msgs/msg/PoseInFrame\n",
    "# A timestamped pose for an object or reference frame in 3D space\n",
    "builtin_interfaces/Time timestamp\n",
    "string frame_id\n",
    "geometry_msgs/Pose pose\n",
    dep!("builtin_interfaces/Time"),
    "int32 sec\n",
    "uint32 nanosec\n",
    geometry_pose_deps!(),
);

/// The JSON Schema of the episode channel's messages.
pub(crate) fn episode_json_schema() -> String {
    let strings = serde_json::json!({"type": "array", "items": {"type": "string"}});
    let schema = serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": EPISODE_SCHEMA_NAME,
        "description": "Closes one space-rs episode: written after its steps on /step, with its metadata and step count.",
        "type": "object",
        "required": ["format_version", "step_count", "meta"],
        "properties": {
            "format_version": {"type": "integer", "description": "Layout version of the file (1)."},
            "step_count": {"type": "integer", "minimum": 0, "description": "Number of /step messages of this episode, all written before this message."},
            "log_time_ns": {"type": "array", "items": {"type": "integer", "minimum": 0}, "minItems": 2, "maxItems": 2, "description": "Log times of the episode's first and last step on the file's one timeline, ns (absent in files written before 2026-12-17)."},
            "meta": {
                "type": "object",
                "properties": {
                    "episode_id": {"type": "integer", "minimum": 0},
                    "robot": {"type": "string", "description": "Robot model, e.g. fr3, ur5, hand_held_gripper."},
                    "hardware_unit": {"type": "string", "description": "Which physical (or simulated) unit of that model."},
                    "controller": {
                        "type": "object",
                        "properties": {
                            "name": {"type": "string"},
                            "gains": {"type": "object", "additionalProperties": {"type": "array", "items": {"type": "number"}}}
                        }
                    },
                    "control_rate_hz": {"type": "number", "description": "Policy step rate, Hz (0 when unknown)."},
                    "task": {"type": "string"},
                    "instruction": {"type": "string"},
                    "seed": {"type": "integer", "minimum": 0},
                    "source": {"enum": ["robot", "hand_held"]},
                    "rotation_convention": {"enum": ["rotation_vector", "euler_xyz"]},
                    "task_obs_names": strings,
                    "joint_names": strings,
                    "success": {"type": ["boolean", "null"]},
                    "extra": {"type": "object", "additionalProperties": {"type": "string"}}
                }
            }
        }
    });
    schema.to_string()
}

/// The 4-byte encapsulation header of little-endian plain CDR.
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Appends CDR fields to a buffer that starts with the encapsulation header.
struct CdrWriter<'a> {
    buf: &'a mut Vec<u8>,
}

impl<'a> CdrWriter<'a> {
    fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&CDR_LE_HEADER);
        Self { buf }
    }

    fn align(&mut self, n: usize) {
        let rem = (self.buf.len() - CDR_LE_HEADER.len()) % n;
        if rem != 0 {
            self.buf.resize(self.buf.len() + n - rem, 0);
        }
    }

    fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn string(&mut self, s: &str) {
        // Lengths are checked by the caller (frame ids are short constants).
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        if !v.is_empty() {
            self.align(8);
            self.buf.reserve(v.len() * 8);
            for x in v {
                self.buf.extend_from_slice(&x.to_le_bytes());
            }
        }
    }

    fn pose(&mut self, p: &Pose) {
        for x in p.position.iter() {
            self.f64(*x);
        }
        // nalgebra stores quaternion coordinates as [x, y, z, w], the
        // geometry_msgs/Quaternion field order.
        for x in p.rotation.coords.iter() {
            self.f64(*x);
        }
    }
}

/// Reads CDR fields out of one message, with bounds checks on every read.
struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
}

/// What went wrong decoding one message (a fixed description).
pub(crate) type DecodeError = &'static str;

impl<'a> CdrReader<'a> {
    fn new(data: &'a [u8]) -> Result<Self, DecodeError> {
        match data.get(..4) {
            Some(h) if h[0] == 0 && h[1] == 1 => Ok(Self { data, pos: 4 }),
            Some(_) => Err("not little-endian plain CDR (encapsulation header is not 00 01)"),
            None => Err("shorter than the 4-byte CDR header"),
        }
    }

    fn align(&mut self, n: usize) {
        let rem = (self.pos - CDR_LE_HEADER.len()) % n;
        if rem != 0 {
            self.pos += n - rem;
        }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let end = self.pos.checked_add(N).ok_or("field offset overflows")?;
        let bytes = self.data.get(self.pos..end).ok_or("message ends early")?;
        self.pos = end;
        // The slice has exactly N bytes.
        bytes.try_into().map_err(|_| "message ends early")
    }

    fn u32(&mut self) -> Result<u32, DecodeError> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take()?))
    }

    fn u64(&mut self) -> Result<u64, DecodeError> {
        self.align(8);
        Ok(u64::from_le_bytes(self.take()?))
    }

    fn f64(&mut self) -> Result<f64, DecodeError> {
        self.align(8);
        Ok(f64::from_le_bytes(self.take()?))
    }

    /// A `float64[]` sequence as a byte slice of `8 × count` bytes.
    fn f64_seq_bytes(&mut self) -> Result<&'a [u8], DecodeError> {
        let n = self.u32()? as usize;
        if n == 0 {
            return Ok(&[]);
        }
        self.align(8);
        let len = n.checked_mul(8).ok_or("sequence length overflows")?;
        let end = self
            .pos
            .checked_add(len)
            .ok_or("sequence length overflows")?;
        let bytes = self
            .data
            .get(self.pos..end)
            .ok_or("sequence runs past the end of the message")?;
        self.pos = end;
        Ok(bytes)
    }

    fn f64_vec(&mut self) -> Result<Vec<f64>, DecodeError> {
        let bytes = self.f64_seq_bytes()?;
        Ok(f64s_from_le(bytes))
    }

    fn pose(&mut self) -> Result<Pose, DecodeError> {
        let position = Vector3::new(self.f64()?, self.f64()?, self.f64()?);
        let (x, y, z, w) = (self.f64()?, self.f64()?, self.f64()?, self.f64()?);
        // Unchecked: keep the stored bits exactly (no renormalisation).
        let rotation = UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z));
        Ok(Pose::new(position, rotation))
    }
}

fn f64s_from_le(bytes: &[u8]) -> Vec<f64> {
    bytes
        .chunks_exact(8)
        .map(|c| {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            f64::from_le_bytes(a)
        })
        .collect()
}

/// Encodes one step (and the id of its episode) as a `space_rs_msgs/msg/Step` CDR message.
pub(crate) fn encode_step(buf: &mut Vec<u8>, episode_id: u64, step: &Step) {
    let mut w = CdrWriter::new(buf);
    w.u64(episode_id);
    w.u64(step.timestamp_ns);
    w.pose(&step.tcp_to_base);
    w.f64(step.gripper_width);
    w.f64(step.gripper_target);
    match &step.command {
        Some(c) => w.f64_seq(c.as_slice()),
        None => w.f64_seq(&[]),
    }
    w.f64_seq(&step.joint_positions);
    w.f64_seq(&step.task_obs);
}

/// Decodes a `space_rs_msgs/msg/Step` CDR message into its episode id and step.
pub(crate) fn decode_step(data: &[u8]) -> Result<(u64, Step), DecodeError> {
    let mut r = CdrReader::new(data)?;
    let episode_id = r.u64()?;
    let timestamp_ns = r.u64()?;
    let tcp_to_base = r.pose()?;
    let gripper_width = r.f64()?;
    let gripper_target = r.f64()?;
    let command = {
        let bytes = r.f64_seq_bytes()?;
        match bytes.len() {
            0 => None,
            48 => {
                let mut c = [0.0; 6];
                for (v, b) in c.iter_mut().zip(bytes.chunks_exact(8)) {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(b);
                    *v = f64::from_le_bytes(a);
                }
                Some(Vec6::from(c))
            }
            _ => return Err("command has neither 0 nor 6 values"),
        }
    };
    let joint_positions = r.f64_vec()?;
    let task_obs = r.f64_vec()?;
    Ok((
        episode_id,
        Step {
            timestamp_ns,
            tcp_to_base,
            gripper_width,
            gripper_target,
            command,
            joint_positions,
            task_obs,
        },
    ))
}

/// Encodes a TCP pose as a `foxglove_msgs/msg/PoseInFrame` CDR message.
pub(crate) fn encode_pose_in_frame(buf: &mut Vec<u8>, timestamp_ns: u64, pose: &Pose) {
    let mut w = CdrWriter::new(buf);
    // builtin_interfaces/Time: int32 sec (saturating past 2038), uint32 nanosec.
    let sec = i32::try_from(timestamp_ns / 1_000_000_000).unwrap_or(i32::MAX);
    w.i32(sec);
    w.u32((timestamp_ns % 1_000_000_000) as u32);
    w.string(BASE_FRAME_ID);
    w.pose(pose);
}

#[cfg(test)]
/// Decodes a `PoseInFrame` CDR message (tests only: readers skip this channel).
pub(crate) fn decode_pose_in_frame(data: &[u8]) -> Result<(i32, u32, String, Pose), DecodeError> {
    let mut r = CdrReader::new(data)?;
    let sec = r.u32()? as i32;
    let nanosec = r.u32()?;
    let len = r.u32()? as usize;
    let end = r.pos + len;
    let bytes = r.data.get(r.pos..end).ok_or("frame id runs past the end")?;
    let frame = String::from_utf8_lossy(&bytes[..len.saturating_sub(1)]).into_owned();
    r.pos = end;
    let pose = r.pose()?;
    Ok((sec, nanosec, frame, pose))
}
