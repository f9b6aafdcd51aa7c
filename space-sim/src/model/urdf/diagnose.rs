//! Diagnosis of files `urdf-rs` rejects: a scan of the XML that finds the first element
//! that is not well formed, misses a required attribute or child, or has a number that
//! does not parse, and says where (line:column, the joint or link it belongs to).

use std::collections::HashMap;
use std::path::Path;

use quick_xml::events::{BytesStart, Event};

use crate::error::Error;

const JOINT_TYPES: [&str; 7] = [
    "revolute",
    "continuous",
    "prismatic",
    "fixed",
    "floating",
    "planar",
    "spherical",
];

/// One open element during the diagnostic scan.
struct Open {
    tag: String,
    /// The `name` attribute (for links and joints).
    name: Option<String>,
    /// Where it starts, "line:col".
    at: String,
    /// Tags of the child elements seen.
    children: Vec<String>,
}

/// Finds the element of `text` that made `urdf-rs` fail with `message`.
pub(super) fn diagnose(text: &str, path: &Path, message: &str) -> Error {
    match scan(text) {
        Some(Found::JointType { joint, joint_type }) => Error::UnsupportedJointType {
            path: path.to_path_buf(),
            joint,
            joint_type,
            message: format!(
                "not a URDF joint type (expected one of {})",
                JOINT_TYPES.join(", ")
            ),
        },
        Some(Found::Malformed { element, message }) => Error::MalformedUrdf {
            path: path.to_path_buf(),
            element,
            message,
        },
        None => Error::MalformedUrdf {
            path: path.to_path_buf(),
            element: "<robot>".into(),
            message: message.to_string(),
        },
    }
}

enum Found {
    JointType { joint: String, joint_type: String },
    Malformed { element: String, message: String },
}

fn line_col(text: &str, pos: usize) -> String {
    let pos = pos.min(text.len());
    let before = &text.as_bytes()[..pos];
    let line = before.iter().filter(|b| **b == b'\n').count() + 1;
    let col = before.iter().rev().take_while(|b| **b != b'\n').count() + 1;
    format!("{line}:{col}")
}

/// Describes the element being checked, e.g. "joint `j1` <limit> (line 12:7)".
fn describe(stack: &[Open], tag: &str, at: &str) -> String {
    let owner = stack
        .iter()
        .rev()
        .find(|o| (o.tag == "joint" || o.tag == "link") && o.name.is_some());
    match owner {
        Some(o) if tag != o.tag => format!(
            "{} `{}` <{tag}> (line {at})",
            o.tag,
            o.name.as_deref().unwrap_or("")
        ),
        _ => format!("<{tag}> (line {at})"),
    }
}

fn scan(text: &str) -> Option<Found> {
    let mut reader = quick_xml::Reader::from_str(text);
    reader.config_mut().check_end_names = true;
    let mut stack: Vec<Open> = Vec::new();
    let mut saw_root = false;
    loop {
        let start = usize::try_from(reader.buffer_position()).unwrap_or(usize::MAX);
        let event = match reader.read_event() {
            Ok(e) => e,
            Err(e) => {
                let pos = usize::try_from(reader.error_position()).unwrap_or(start);
                return Some(Found::Malformed {
                    element: format!("line {}", line_col(text, pos)),
                    message: format!("not well-formed XML: {e}"),
                });
            }
        };
        // Skip leading whitespace so the position points at '<'.
        let skip = text
            .get(start..)
            .map(|s| s.len() - s.trim_start().len())
            .unwrap_or(0);
        let at = line_col(text, start + skip);
        match event {
            Event::Start(e) => {
                if let Some(found) = open_element(&mut stack, &mut saw_root, &e, at, false) {
                    return Some(found);
                }
            }
            Event::Empty(e) => {
                if let Some(found) = open_element(&mut stack, &mut saw_root, &e, at, true) {
                    return Some(found);
                }
            }
            Event::End(_) => {
                let open = stack.pop()?;
                if let Some(found) = check_close(&stack, &open) {
                    return Some(found);
                }
            }
            Event::Eof => {
                if let Some(open) = stack.last() {
                    return Some(Found::Malformed {
                        element: describe(&stack[..stack.len() - 1], &open.tag, &open.at),
                        message: "element is never closed".into(),
                    });
                }
                if !saw_root {
                    return Some(Found::Malformed {
                        element: "document".into(),
                        message: "no <robot> element".into(),
                    });
                }
                return None;
            }
            _ => {}
        }
    }
}

/// Checks a start (or empty) element and records it on `stack`.
fn open_element(
    stack: &mut Vec<Open>,
    saw_root: &mut bool,
    e: &BytesStart<'_>,
    at: String,
    is_empty: bool,
) -> Option<Found> {
    let tag = String::from_utf8_lossy(e.name().as_ref()).into_owned();
    if stack.is_empty() {
        if *saw_root {
            return Some(Found::Malformed {
                element: format!("<{tag}> (line {at})"),
                message: "a second root element".into(),
            });
        }
        *saw_root = true;
        if tag != "robot" {
            return Some(Found::Malformed {
                element: format!("<{tag}> (line {at})"),
                message: "the root element must be <robot>".into(),
            });
        }
    }
    let attrs = match attributes(e) {
        Ok(a) => a,
        Err(message) => {
            return Some(Found::Malformed {
                element: describe(stack, &tag, &at),
                message,
            })
        }
    };
    if let Some(found) = check_element(stack, &tag, &attrs, &at) {
        return Some(found);
    }
    if let Some(parent) = stack.last_mut() {
        parent.children.push(tag.clone());
    }
    let open = Open {
        tag,
        name: attrs.get("name").cloned(),
        at,
        children: Vec::new(),
    };
    if is_empty {
        check_close(stack, &open)
    } else {
        stack.push(open);
        None
    }
}

fn attributes(e: &BytesStart<'_>) -> std::result::Result<HashMap<String, String>, String> {
    let mut out = HashMap::new();
    for a in e.attributes() {
        let a = a.map_err(|err| format!("bad attribute: {err}"))?;
        let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        let value = a
            .unescape_value()
            .map_err(|err| format!("bad value of attribute `{key}`: {err}"))?
            .into_owned();
        out.insert(key, value);
    }
    Ok(out)
}

fn check_element(
    stack: &[Open],
    tag: &str,
    attrs: &HashMap<String, String>,
    at: &str,
) -> Option<Found> {
    let parent = stack.last().map(|o| o.tag.as_str());
    let malformed = |message: String| {
        Some(Found::Malformed {
            element: describe(stack, tag, at),
            message,
        })
    };
    let need = |key: &str| -> Option<Found> {
        if attrs.contains_key(key) {
            None
        } else {
            malformed(format!("missing attribute `{key}`"))
        }
    };
    let floats = |key: &str, count: usize, required: bool| -> Option<Found> {
        match attrs.get(key) {
            None if required => malformed(format!("missing attribute `{key}`")),
            None => None,
            Some(v) => {
                let parsed: Vec<Option<f64>> = v
                    .split_whitespace()
                    .map(|s| s.parse::<f64>().ok())
                    .collect();
                if parsed.len() == count && parsed.iter().all(Option::is_some) {
                    None
                } else {
                    malformed(format!(
                        "attribute `{key}` = \"{v}\" must be {count} number{}",
                        if count == 1 { "" } else { "s" }
                    ))
                }
            }
        }
    };
    match (parent, tag) {
        (Some("robot"), "link") => need("name"),
        (Some("robot"), "joint") => {
            if let Some(f) = need("name") {
                return Some(f);
            }
            let name = attrs.get("name").cloned().unwrap_or_default();
            match attrs.get("type") {
                None => Some(Found::Malformed {
                    element: format!("joint `{name}` (line {at})"),
                    message: "missing attribute `type`".into(),
                }),
                Some(t) if !JOINT_TYPES.contains(&t.as_str()) => Some(Found::JointType {
                    joint: name,
                    joint_type: t.clone(),
                }),
                Some(_) => None,
            }
        }
        (Some("robot"), "material") | (Some("visual"), "material") => {
            if parent == Some("robot") {
                need("name")
            } else {
                None
            }
        }
        (_, "origin") => floats("xyz", 3, false).or_else(|| floats("rpy", 3, false)),
        (Some("joint"), "axis") => floats("xyz", 3, true),
        (Some("joint"), "parent") | (Some("joint"), "child") => need("link"),
        (Some("joint"), "limit") => ["lower", "upper", "effort"]
            .iter()
            .find_map(|k| floats(k, 1, false))
            .or_else(|| floats("velocity", 1, true)),
        (Some("joint"), "mimic") => need("joint")
            .or_else(|| floats("multiplier", 1, false))
            .or_else(|| floats("offset", 1, false)),
        (Some("joint"), "dynamics") => {
            floats("damping", 1, false).or_else(|| floats("friction", 1, false))
        }
        (Some("joint"), "safety_controller") => floats("k_velocity", 1, true),
        (Some("inertial"), "mass") => floats("value", 1, true),
        (Some("inertial"), "inertia") => ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]
            .iter()
            .find_map(|k| floats(k, 1, true)),
        (Some("geometry"), "box") => floats("size", 3, true),
        (Some("geometry"), "cylinder") | (Some("geometry"), "capsule") => {
            floats("radius", 1, true).or_else(|| floats("length", 1, true))
        }
        (Some("geometry"), "sphere") => floats("radius", 1, true),
        (Some("geometry"), "mesh") => need("filename").or_else(|| floats("scale", 3, false)),
        (Some("geometry"), other) => malformed(format!("unknown geometry <{other}>")),
        (Some("material"), "color") => floats("rgba", 4, true),
        _ => None,
    }
}

fn check_close(stack: &[Open], open: &Open) -> Option<Found> {
    let has = |t: &str| open.children.iter().any(|c| c == t);
    let malformed = |message: String| {
        Some(Found::Malformed {
            element: describe(stack, &open.tag, &open.at),
            message,
        })
    };
    let inside_robot = stack.last().map(|o| o.tag.as_str()) == Some("robot");
    match open.tag.as_str() {
        "joint" if inside_robot => {
            let name = open.name.as_deref().unwrap_or("");
            for side in ["parent", "child"] {
                if !has(side) {
                    return Some(Found::Malformed {
                        element: format!("joint `{name}` (line {})", open.at),
                        message: format!("missing <{side} link=\"…\"/>"),
                    });
                }
            }
            None
        }
        "inertial" => {
            for t in ["mass", "inertia"] {
                if !has(t) {
                    return malformed(format!("missing <{t}>"));
                }
            }
            None
        }
        "visual" | "collision" if !has("geometry") => malformed("missing <geometry>".into()),
        "geometry" => {
            let n = open.children.len();
            if n != 1 {
                malformed(format!("must hold exactly one shape, found {n}"))
            } else {
                None
            }
        }
        _ => None,
    }
}
