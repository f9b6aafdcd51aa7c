//! The URDF loader: `urdf-rs` parses, this module checks and folds.
//!
//! [`load`] runs the steps of [`Loader::build`] in order: the tree (unique
//! names, every reference defined, one parent per link, no cycle, one root;
//! `chain`), the arm chain from the base to the TCP (which joints move
//! which arm body, the flange after them; `chain`), the walk of the base's
//! subtree into links, arm joints and gripper joints with every element
//! checked (`subtree`, `elements`), and the finished model (frames, warnings,
//! every moving body with mass).
//!
//! When `urdf-rs` rejects a file, a second pass over the XML (`diagnose`)
//! locates the offending element (line:column, joint or link name) so the
//! error says where and what; `urdf-rs`'s own message is the fallback.

use std::path::{Path, PathBuf};

use super::{Attachment, ChainSpec, FrameRef, LoadOptions, RobotModel};
use crate::error::{Error, Result};

mod chain;
mod diagnose;
mod elements;
mod subtree;

use diagnose::diagnose;
use subtree::Parts;

/// Largest plausible |position limit| of a rotational joint: two turns, rad.
const MAX_ROTATIONAL_RANGE: f64 = 4.0 * std::f64::consts::PI + 1e-6;
/// Largest plausible |position limit| of a prismatic joint, m.
const MAX_PRISMATIC_RANGE: f64 = 10.0;
/// Largest plausible velocity limit of a rotational joint, rad/s.
const MAX_ROTATIONAL_VELOCITY: f64 = 100.0;
/// Largest plausible velocity limit of a prismatic joint, m/s.
const MAX_PRISMATIC_VELOCITY: f64 = 10.0;
/// Largest plausible effort limit, N·m or N.
const MAX_EFFORT: f64 = 1e5;
/// Relative slack (of the trace) allowed in the triangle inequality.
const TRIANGLE_TOLERANCE: f64 = 1e-6;
/// Largest plausible |coordinate| of an `<origin>` offset, m.
const MAX_OFFSET: f64 = 1e3;
/// Largest plausible link mass, kg.
const MAX_MASS: f64 = 1e5;
/// Largest plausible principal moment of inertia, kg·m².
const MAX_INERTIA: f64 = 1e5;

/// Loads URDF `text` (from `path`, meshes relative to `base_dir`).
pub(super) fn load(
    text: &str,
    path: &Path,
    base_dir: Option<&Path>,
    spec: &ChainSpec,
    options: &LoadOptions,
) -> Result<RobotModel> {
    let robot = match urdf_rs::read_from_string(text) {
        Ok(robot) => robot,
        Err(e) => return Err(diagnose(text, path, &e.to_string())),
    };
    if robot.links.is_empty() {
        // urdf-rs accepts any root element; say what is wrong with it.
        return Err(diagnose(text, path, "no <link> elements"));
    }
    Loader {
        path,
        base_dir,
        options,
        robot: &robot,
        warnings: Vec::new(),
    }
    .build(spec)
}

/// One load of a parsed URDF: its source, its options and the warnings so
/// far.
struct Loader<'a> {
    path: &'a Path,
    base_dir: Option<&'a Path>,
    options: &'a LoadOptions,
    robot: &'a urdf_rs::Robot,
    warnings: Vec<String>,
}

impl Loader<'_> {
    fn path(&self) -> PathBuf {
        self.path.to_path_buf()
    }

    /// The robot model of the chain `spec`: the tree, the chain, the walk of
    /// the base's subtree, the finished model.
    fn build(mut self, spec: &ChainSpec) -> Result<RobotModel> {
        if self.robot.links.is_empty() {
            return Err(Error::MalformedUrdf {
                path: self.path(),
                element: "<robot>".into(),
                message: "no <link> elements (is the root element <robot>?)".into(),
            });
        }
        let tree = self.tree()?;
        let chain = self.chain(spec, &tree)?;
        let parts = self.walk(spec, &tree, &chain)?;
        self.finish(spec, parts)
    }

    /// The model from the walked parts: the flange and TCP frames, a warning
    /// per gripper joint that moves no mass, and every moving arm body with
    /// mass (its own or a fixed child's).
    fn finish(mut self, spec: &ChainSpec, parts: Parts) -> Result<RobotModel> {
        let Parts {
            joints,
            gripper_joints,
            links,
        } = parts;
        let frame_of = |name: &str| -> Option<FrameRef> {
            links
                .iter()
                .find(|l| l.name == name)
                .and_then(|l| match l.attached_to {
                    Attachment::Body(body) => Some(FrameRef {
                        body,
                        offset: l.offset,
                    }),
                    Attachment::Gripper(_) => None,
                })
        };
        let (Some(flange), Some(tcp)) = (frame_of(&spec.flange), frame_of(&spec.tcp)) else {
            return Err(Error::Topology {
                path: self.path(),
                element: format!("chain `{}` -> `{}`", spec.base, spec.tcp),
                message: "flange or TCP is not rigidly attached to the arm".into(),
            });
        };
        for (j, gj) in gripper_joints.iter().enumerate() {
            let massless = !links
                .iter()
                .any(|l| l.attached_to == Attachment::Gripper(j) && l.inertial.is_some());
            if massless {
                self.warnings.push(format!(
                    "joint `{}` (off the arm chain) moves no mass: link `{}` has no <inertial>",
                    gj.name, gj.child_link
                ));
            }
        }
        let model = RobotModel {
            name: self.robot.name.clone(),
            source: self.path(),
            spec: spec.clone(),
            joints,
            gripper_joints,
            links,
            flange,
            tcp,
            warnings: std::mem::take(&mut self.warnings),
        };
        for (i, j) in model.joints.iter().enumerate() {
            if model
                .body_inertial(i + 1, super::GripperInertia::Included)
                .is_none()
            {
                return Err(Error::InvalidMass {
                    path: self.path(),
                    element: format!("link `{}` <inertial><mass>", j.child_link),
                    mass: 0.0,
                    message: format!(
                        "moved by joint `{}` but has no mass (nor any link fixed to it)",
                        j.name
                    ),
                });
            }
        }
        Ok(model)
    }

    fn unsupported_type(&self, j: &urdf_rs::Joint) -> Error {
        let t = match j.joint_type {
            urdf_rs::JointType::Floating => "floating",
            urdf_rs::JointType::Planar => "planar",
            urdf_rs::JointType::Spherical => "spherical",
            urdf_rs::JointType::Revolute => "revolute",
            urdf_rs::JointType::Continuous => "continuous",
            urdf_rs::JointType::Prismatic => "prismatic",
            urdf_rs::JointType::Fixed => "fixed",
        };
        Error::UnsupportedJointType {
            path: self.path(),
            joint: j.name.clone(),
            joint_type: t.into(),
            message: "the arm model supports revolute, continuous, prismatic and fixed joints below the chain base".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::model::{ChainSpec, GripperInertia, RobotModel};

    /// `base` → j1 → `l1` (→ fixed `tcp`), and a finger `f1` whose mimic
    /// finger `f2` follows it, each replacement applied once.
    fn arm(replace: &[(&str, &str)]) -> String {
        let mut s = r#"<robot name="arm">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.1"/></geometry></collision></link>
  <link name="tcp"/>
  <link name="f1"><inertial><mass value="0.1"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="f2"><inertial><mass value="0.1"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="2"/></joint>
  <joint name="t" type="fixed"><parent link="l1"/><child link="tcp"/><origin xyz="0 0 0.2"/></joint>
  <joint name="fj1" type="prismatic"><parent link="l1"/><child link="f1"/><axis xyz="1 0 0"/>
    <limit lower="-0.04" upper="0.04" effort="20" velocity="0.2"/></joint>
  <joint name="fj2" type="prismatic"><parent link="l1"/><child link="f2"/><axis xyz="1 0 0"/>
    <limit lower="-0.04" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="fj1" multiplier="1" offset="0"/></joint>
</robot>"#
            .to_string();
        for (from, to) in replace {
            assert!(s.contains(from), "{from}");
            s = s.replacen(from, to, 1);
        }
        s
    }

    fn load(text: &str) -> crate::Result<RobotModel> {
        RobotModel::from_urdf_str(text, "t.urdf", &ChainSpec::new("base", "l1", "tcp"))
    }

    /// Found by the `urdf_loader` fuzz target's invariant (a loaded model's
    /// nominal model is finite): these loaded, and gave NaN or infinite
    /// poses, mass matrices or gravity torques.
    #[test]
    fn non_finite_or_absurd_numbers_are_refused() {
        let model = load(&arm(&[])).unwrap();
        let nominal = model.nominal::<1>(GripperInertia::Included).unwrap();
        let q = nalgebra::SVector::<f64, 1>::zeros();
        assert!(nominal.mass_matrix(&q)[0].is_finite());
        // A 1 km offset is still accepted.
        load(&arm(&[(r#"xyz="0 0 0.3""#, r#"xyz="1000 0 0.3""#)])).unwrap();

        let cases: [(&str, &str, &[&str]); 9] = [
            (
                r#"xyz="0 0 0.3""#,
                r#"xyz="nan 0 0.3""#,
                &["joint `j1` <origin>", "finite"],
            ),
            (
                r#"xyz="0 0 0.3""#,
                r#"xyz="inf 0 0.3""#,
                &["joint `j1` <origin>"],
            ),
            (
                r#"rpy="0 0 0""#,
                r#"rpy="0 NaN 0""#,
                &["joint `j1` <origin>"],
            ),
            (
                r#"xyz="0 0 0.3""#,
                r#"xyz="1e150 0 0.3""#,
                &["joint `j1` <origin>", "1000 m"],
            ),
            (
                r#"xyz="0 0 0.1""#,
                r#"xyz="1e200 0 0.1""#,
                &["link `l1` <inertial><origin>"],
            ),
            (
                r#"xyz="0 0 0""#,
                r#"xyz="0 -inf 0""#,
                &["link `l1` <collision> #1 <origin>"],
            ),
            (
                r#"multiplier="1""#,
                r#"multiplier="nan""#,
                &["joint `fj2` <mimic>", "finite"],
            ),
            (
                r#"<mass value="1"/>"#,
                r#"<mass value="1e308"/>"#,
                &["<mass>", "absurd"],
            ),
            (
                r#"ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01""#,
                r#"ixx="1e308" ixy="0" ixz="0" iyy="1e308" iyz="0" izz="1e308""#,
                &["<inertia>", "absurd"],
            ),
        ];
        for (from, to, needles) in cases {
            let err = load(&arm(&[(from, to)])).expect_err(to).to_string();
            assert!(err.contains("t.urdf"), "{err}");
            for n in needles {
                assert!(err.contains(n), "`{n}` not in: {err}");
            }
        }
    }
}
