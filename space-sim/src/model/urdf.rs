//! The URDF loader: `urdf-rs` parses, this module checks and folds.
//!
//! When `urdf-rs` rejects a file, a second pass over the XML ([`diagnose`])
//! locates the offending element (line:column, joint or link name) so the
//! error says where and what; `urdf-rs`'s own message is the fallback.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, SymmetricEigen, Translation3, Unit, UnitQuaternion, Vector3};
use quick_xml::events::{BytesStart, Event};

use super::{
    ArmJoint, Attachment, ChainSpec, Collision, CollisionShape, FrameRef, GripperJoint, Inertial,
    JointDynamics, JointKind, JointLimits, LinkInfo, LoadOptions, Mimic, RobotModel,
};
use crate::error::{Error, Result};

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

    fn build(mut self, spec: &ChainSpec) -> Result<RobotModel> {
        let robot = self.robot;
        if robot.links.is_empty() {
            return Err(Error::MalformedUrdf {
                path: self.path(),
                element: "<robot>".into(),
                message: "no <link> elements (is the root element <robot>?)".into(),
            });
        }

        // Names.
        let mut link_index = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(Error::DuplicateName {
                    path: self.path(),
                    kind: "link",
                    name: l.name.clone(),
                });
            }
        }
        let mut joint_index = HashMap::new();
        for (i, j) in robot.joints.iter().enumerate() {
            if joint_index.insert(j.name.as_str(), i).is_some() {
                return Err(Error::DuplicateName {
                    path: self.path(),
                    kind: "joint",
                    name: j.name.clone(),
                });
            }
        }

        // References and the parent relation.
        let mut parent_joint: HashMap<&str, usize> = HashMap::new();
        let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
        for (i, j) in robot.joints.iter().enumerate() {
            for (side, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !link_index.contains_key(link.as_str()) {
                    return Err(Error::MissingLink {
                        path: self.path(),
                        element: format!("joint `{}` <{side}>", j.name),
                        link: link.clone(),
                    });
                }
            }
            if j.parent.link == j.child.link {
                return Err(Error::Topology {
                    path: self.path(),
                    element: format!("joint `{}`", j.name),
                    message: format!("link `{}` is its own parent (a cycle)", j.parent.link),
                });
            }
            if let Some(&other) = parent_joint.get(j.child.link.as_str()) {
                return Err(Error::Topology {
                    path: self.path(),
                    element: format!("link `{}`", j.child.link),
                    message: format!(
                        "has two parent joints, `{}` and `{}` (a URDF must be a tree)",
                        robot.joints[other].name, j.name
                    ),
                });
            }
            parent_joint.insert(j.child.link.as_str(), i);
            children.entry(j.parent.link.as_str()).or_default().push(i);
        }
        for j in &robot.joints {
            if let Some(m) = &j.mimic {
                if !joint_index.contains_key(m.joint.as_str()) {
                    return Err(Error::MissingJoint {
                        path: self.path(),
                        element: format!("joint `{}` <mimic>", j.name),
                        joint: m.joint.clone(),
                    });
                }
            }
        }

        // Cycles: walk up from every link; more steps than links means a loop.
        for l in &robot.links {
            let mut seen = Vec::new();
            let mut cur = l.name.as_str();
            while let Some(&ji) = parent_joint.get(cur) {
                if seen.contains(&cur) {
                    let start = seen.iter().position(|s| *s == cur).unwrap_or(0);
                    let mut cycle: Vec<&str> = seen[start..].to_vec();
                    cycle.push(cur);
                    return Err(Error::Topology {
                        path: self.path(),
                        element: format!("link `{cur}`"),
                        message: format!("the joints form a cycle: {}", cycle.join(" <- ")),
                    });
                }
                seen.push(cur);
                cur = robot.joints[ji].parent.link.as_str();
            }
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !parent_joint.contains_key(n))
            .collect();
        if roots.len() != 1 {
            return Err(Error::Topology {
                path: self.path(),
                element: "<robot>".into(),
                message: format!(
                    "{} root links ({}); the links must form one tree",
                    roots.len(),
                    roots.join(", ")
                ),
            });
        }

        // The chain.
        for (what, link) in [
            ("chain base", &spec.base),
            ("chain flange", &spec.flange),
            ("chain TCP", &spec.tcp),
        ] {
            if !link_index.contains_key(link.as_str()) {
                return Err(Error::MissingLink {
                    path: self.path(),
                    element: format!("the requested {what}"),
                    link: link.clone(),
                });
            }
        }
        let mut path_joints = Vec::new(); // tcp → base
        let mut path_links = vec![spec.tcp.as_str()];
        let mut cur = spec.tcp.as_str();
        while cur != spec.base {
            let Some(&ji) = parent_joint.get(cur) else {
                return Err(Error::Topology {
                    path: self.path(),
                    element: format!("link `{}`", spec.tcp),
                    message: format!(
                        "the TCP is not below the chain base `{}` (its root is `{cur}`)",
                        spec.base
                    ),
                });
            };
            path_joints.push(ji);
            cur = robot.joints[ji].parent.link.as_str();
            path_links.push(cur);
        }
        path_joints.reverse();
        path_links.reverse();
        let Some(flange_pos) = path_links.iter().position(|l| *l == spec.flange) else {
            return Err(Error::Topology {
                path: self.path(),
                element: format!("link `{}`", spec.flange),
                message: format!(
                    "the flange is not on the chain from `{}` to `{}`",
                    spec.base, spec.tcp
                ),
            });
        };
        // path_joints[k] connects path_links[k] → path_links[k + 1].
        let mut body_of_joint: HashMap<usize, usize> = HashMap::new();
        for (k, &ji) in path_joints.iter().enumerate() {
            let j = &robot.joints[ji];
            match j.joint_type {
                urdf_rs::JointType::Fixed => {}
                urdf_rs::JointType::Revolute
                | urdf_rs::JointType::Continuous
                | urdf_rs::JointType::Prismatic => {
                    if k >= flange_pos {
                        return Err(Error::Topology {
                            path: self.path(),
                            element: format!("joint `{}`", j.name),
                            message: format!(
                                "moves between the flange `{}` and the TCP `{}`; the flange must come after the last arm joint",
                                spec.flange, spec.tcp
                            ),
                        });
                    }
                    if j.mimic.is_some() {
                        return Err(Error::Unsupported {
                            path: self.path(),
                            element: format!("joint `{}` <mimic>", j.name),
                            message: "a mimic joint in the arm chain is not supported".into(),
                        });
                    }
                    body_of_joint.insert(ji, body_of_joint.len() + 1);
                }
                _ => return Err(self.unsupported_type(j)),
            }
        }
        if body_of_joint.is_empty() {
            return Err(Error::Topology {
                path: self.path(),
                element: format!("chain `{}` -> `{}`", spec.base, spec.tcp),
                message: "has no moving joints".into(),
            });
        }
        let dof = body_of_joint.len();

        // Walk the base's subtree.
        let mut joints: Vec<Option<ArmJoint>> = vec![None; dof];
        let mut gripper_joints = Vec::new();
        let mut links = Vec::new();
        // (link, attachment, offset in it, below the flange)
        let mut stack = vec![(
            spec.base.as_str(),
            Attachment::Body(0),
            Isometry3::identity(),
            false,
        )];
        let mut visited = HashSet::new();
        while let Some((name, attached_to, offset, gripper)) = stack.pop() {
            if !visited.insert(name) {
                continue;
            }
            let link = &robot.links[link_index[name]];
            let inertial = self.inertial(link)?;
            let collisions = self.collisions(link)?;
            links.push(LinkInfo {
                name: name.to_string(),
                attached_to,
                offset,
                inertial,
                collisions,
                gripper,
            });
            let below_flange = gripper || name == spec.flange;
            let kids = children.get(name).map(Vec::as_slice).unwrap_or(&[]);
            let mut pending = Vec::with_capacity(kids.len());
            for &ji in kids {
                let j = &robot.joints[ji];
                let origin = self.origin(&j.origin, || format!("joint `{}` <origin>", j.name))?;
                let child = j.child.link.as_str();
                let kind = match j.joint_type {
                    urdf_rs::JointType::Fixed => {
                        pending.push((child, attached_to, offset * origin, below_flange));
                        continue;
                    }
                    urdf_rs::JointType::Revolute => JointKind::Revolute,
                    urdf_rs::JointType::Continuous => JointKind::Continuous,
                    urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                    _ => return Err(self.unsupported_type(j)),
                };
                let axis = self.axis(j)?;
                let limits = self.limits(j, kind)?;
                let dynamics = j
                    .dynamics
                    .as_ref()
                    .map(|d| JointDynamics {
                        damping: d.damping,
                        friction: d.friction,
                    })
                    .unwrap_or_default();
                let (damping, friction) = (dynamics.damping, dynamics.friction);
                let plausible = |v: f64| v.is_finite() && (0.0..=MAX_EFFORT).contains(&v);
                if !(plausible(damping) && plausible(friction)) {
                    return Err(Error::MalformedUrdf {
                        path: self.path(),
                        element: format!("joint `{}` <dynamics>", j.name),
                        message: format!(
                            "damping {damping} and friction {friction} must be finite, \
                             not negative and at most {MAX_EFFORT}"
                        ),
                    });
                }
                if let Some(&body) = body_of_joint.get(&ji) {
                    joints[body - 1] = Some(ArmJoint {
                        name: j.name.clone(),
                        child_link: child.to_string(),
                        kind,
                        origin: offset * origin,
                        axis,
                        limits,
                        dynamics,
                    });
                    pending.push((child, Attachment::Body(body), Isometry3::identity(), false));
                } else {
                    if let Some(m) = &j.mimic {
                        let (k, c) = (m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0));
                        if !(k.is_finite() && c.is_finite()) {
                            return Err(Error::MalformedUrdf {
                                path: self.path(),
                                element: format!("joint `{}` <mimic>", j.name),
                                message: format!("multiplier {k} and offset {c} must be finite"),
                            });
                        }
                    }
                    let index = gripper_joints.len();
                    gripper_joints.push(GripperJoint {
                        name: j.name.clone(),
                        child_link: child.to_string(),
                        kind,
                        parent: attached_to,
                        origin: offset * origin,
                        axis,
                        limits,
                        dynamics,
                        mimic: j.mimic.as_ref().map(|m| Mimic {
                            joint: m.joint.clone(),
                            multiplier: m.multiplier.unwrap_or(1.0),
                            offset: m.offset.unwrap_or(0.0),
                        }),
                        gripper: below_flange,
                    });
                    pending.push((
                        child,
                        Attachment::Gripper(index),
                        Isometry3::identity(),
                        below_flange,
                    ));
                }
            }
            // Reversed, so that the stack visits children in file order.
            stack.extend(pending.into_iter().rev());
        }
        // Every arm joint is on the path below the base, so the walk met it.
        let joints: Vec<ArmJoint> = joints.into_iter().flatten().collect();
        if joints.len() != dof {
            return Err(Error::Topology {
                path: self.path(),
                element: format!("chain `{}` -> `{}`", spec.base, spec.tcp),
                message: "an arm joint was not reached from the base".into(),
            });
        }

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
            name: robot.name.clone(),
            source: self.path(),
            spec: spec.clone(),
            joints,
            gripper_joints,
            links,
            flange,
            tcp,
            warnings: std::mem::take(&mut self.warnings),
        };

        // Every moving arm body must carry mass (its own or a fixed child's).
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

    /// An `<origin>` as an isometry: finite, the offset within ±[`MAX_OFFSET`].
    fn origin(
        &self,
        p: &urdf_rs::Pose,
        element: impl FnOnce() -> String,
    ) -> Result<Isometry3<f64>> {
        let (xyz, rpy) = (p.xyz.0, p.rpy.0);
        let finite = xyz.iter().chain(&rpy).all(|v| v.is_finite());
        if !finite || xyz.iter().any(|v| v.abs() > MAX_OFFSET) {
            return Err(Error::MalformedUrdf {
                path: self.path(),
                element: element(),
                message: format!(
                    "xyz = {xyz:?}, rpy = {rpy:?}: must be finite, the offset within ±{MAX_OFFSET} m"
                ),
            });
        }
        Ok(pose_to_isometry(p))
    }

    fn axis(&self, j: &urdf_rs::Joint) -> Result<Unit<Vector3<f64>>> {
        let v = Vector3::from(j.axis.xyz.0);
        let n = v.norm();
        if !n.is_finite() || n < 1e-9 {
            return Err(Error::MalformedUrdf {
                path: self.path(),
                element: format!("joint `{}` <axis>", j.name),
                message: format!("axis xyz = {v:?} is not a finite non-zero vector"),
            });
        }
        Ok(Unit::new_normalize(v))
    }

    fn limits(&mut self, j: &urdf_rs::Joint, kind: JointKind) -> Result<JointLimits> {
        let l = &j.limit;
        let element = format!("joint `{}` <limit>", j.name);
        let file = self.path();
        let bad = |message: String| Error::InvalidLimit {
            path: file.clone(),
            element: element.clone(),
            message,
        };
        let absent = l.lower == 0.0 && l.upper == 0.0 && l.effort == 0.0 && l.velocity == 0.0;
        let rotational = kind.is_rotational();
        let (lower, upper) = match kind {
            JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
            _ => {
                if absent {
                    return Err(bad(format!(
                        "missing: a {} joint needs <limit lower upper effort velocity>",
                        if rotational { "revolute" } else { "prismatic" }
                    )));
                }
                if !l.lower.is_finite() || !l.upper.is_finite() {
                    return Err(bad(format!(
                        "position limits [{}, {}] must be finite",
                        l.lower, l.upper
                    )));
                }
                if l.lower >= l.upper {
                    return Err(bad(format!(
                        "lower position limit {} is not below upper {}",
                        l.lower, l.upper
                    )));
                }
                let (max, unit) = if rotational {
                    (MAX_ROTATIONAL_RANGE, "rad")
                } else {
                    (MAX_PRISMATIC_RANGE, "m")
                };
                if l.lower.abs() > max || l.upper.abs() > max {
                    return Err(bad(format!(
                        "position limits [{}, {}] {unit} are absurd (beyond ±{max:.3} {unit})",
                        l.lower, l.upper
                    )));
                }
                (l.lower, l.upper)
            }
        };
        let (max_velocity, velocity_unit) = if rotational {
            (MAX_ROTATIONAL_VELOCITY, "rad/s")
        } else {
            (MAX_PRISMATIC_VELOCITY, "m/s")
        };
        let velocity = if kind == JointKind::Continuous && absent {
            self.warnings.push(format!(
                "joint `{}`: no <limit>; velocity and effort unlimited",
                j.name
            ));
            f64::INFINITY
        } else if l.velocity.is_nan() || l.velocity <= 0.0 {
            return Err(bad(format!(
                "velocity limit {} {velocity_unit} must be positive",
                l.velocity
            )));
        } else if l.velocity.is_infinite() {
            self.warnings
                .push(format!("joint `{}`: no velocity limit", j.name));
            f64::INFINITY
        } else if l.velocity > max_velocity {
            return Err(bad(format!(
                "velocity limit {} {velocity_unit} is absurd (above {max_velocity})",
                l.velocity
            )));
        } else {
            l.velocity
        };
        let effort = if kind == JointKind::Continuous && absent {
            f64::INFINITY
        } else if l.effort.is_nan() || l.effort <= 0.0 {
            return Err(bad(format!("effort limit {} must be positive", l.effort)));
        } else if l.effort.is_infinite() {
            self.warnings
                .push(format!("joint `{}`: no effort limit", j.name));
            f64::INFINITY
        } else if l.effort > MAX_EFFORT {
            return Err(bad(format!(
                "effort limit {} is absurd (above {MAX_EFFORT})",
                l.effort
            )));
        } else {
            l.effort
        };
        Ok(JointLimits {
            lower,
            upper,
            velocity,
            effort,
        })
    }

    fn inertial(&mut self, link: &urdf_rs::Link) -> Result<Option<Inertial>> {
        let i = &link.inertial;
        let m = i.mass.value;
        let element = format!("link `{}` <inertial>", link.name);
        if !m.is_finite() || m < 0.0 {
            return Err(Error::InvalidMass {
                path: self.path(),
                element: format!("{element}<mass>"),
                mass: m,
                message: "must be finite and not negative".into(),
            });
        }
        if m > MAX_MASS {
            return Err(Error::InvalidMass {
                path: self.path(),
                element: format!("{element}<mass>"),
                mass: m,
                message: format!("is absurd (above {MAX_MASS} kg)"),
            });
        }
        let t = &i.inertia;
        #[rustfmt::skip]
        let tensor = Matrix3::new(
            t.ixx, t.ixy, t.ixz,
            t.ixy, t.iyy, t.iyz,
            t.ixz, t.iyz, t.izz,
        );
        if m == 0.0 {
            if tensor.iter().any(|v| *v != 0.0) {
                self.warnings
                    .push(format!("{element}: inertia given with zero mass; ignored"));
            }
            return Ok(None);
        }
        let bad = |message: String| Error::InvalidInertia {
            path: self.path(),
            element: format!("{element}<inertia>"),
            message,
        };
        if tensor.iter().any(|v| !v.is_finite()) {
            return Err(bad("inertia tensor has non-finite entries".into()));
        }
        let eig = SymmetricEigen::new(tensor).eigenvalues;
        let mut p = [eig[0], eig[1], eig[2]];
        p.sort_by(f64::total_cmp);
        if p[0] <= 0.0 {
            return Err(bad(format!(
                "inertia tensor is not positive definite (principal moments {:.6e}, {:.6e}, {:.6e} kg m^2)",
                p[0], p[1], p[2]
            )));
        }
        if p[2] > MAX_INERTIA {
            return Err(bad(format!(
                "principal moment {:.6e} kg m^2 is absurd (above {MAX_INERTIA:e})",
                p[2]
            )));
        }
        let trace = p[0] + p[1] + p[2];
        if p[0] + p[1] < p[2] - TRIANGLE_TOLERANCE * trace {
            return Err(bad(format!(
                "principal moments {:.6e} + {:.6e} < {:.6e} kg m^2 violate the triangle inequality (no rigid body has them)",
                p[0], p[1], p[2]
            )));
        }
        let frame = self.origin(&i.origin, || format!("{element}<origin>"))?;
        let local = Inertial {
            mass: m,
            com: Vector3::zeros(),
            inertia: tensor,
        };
        Ok(Some(local.transformed(&frame)))
    }

    fn collisions(&mut self, link: &urdf_rs::Link) -> Result<Vec<Collision>> {
        let mut out = Vec::with_capacity(link.collision.len());
        for (k, c) in link.collision.iter().enumerate() {
            let element = format!("link `{}` <collision> #{}", link.name, k + 1);
            let positive = |what: &str, values: &[f64]| -> Result<()> {
                if values.iter().all(|v| v.is_finite() && *v > 0.0) {
                    Ok(())
                } else {
                    Err(Error::MalformedUrdf {
                        path: self.path(),
                        element: element.clone(),
                        message: format!("{what} {values:?} must be positive and finite"),
                    })
                }
            };
            let shape = match &c.geometry {
                urdf_rs::Geometry::Box { size } => {
                    positive("box size", &size.0)?;
                    CollisionShape::Box {
                        size: Vector3::from(size.0),
                    }
                }
                urdf_rs::Geometry::Cylinder { radius, length } => {
                    positive("cylinder radius/length", &[*radius, *length])?;
                    CollisionShape::Cylinder {
                        radius: *radius,
                        length: *length,
                    }
                }
                urdf_rs::Geometry::Capsule { radius, length } => {
                    positive("capsule radius", &[*radius])?;
                    if !(length.is_finite() && *length >= 0.0) {
                        positive("capsule length", &[*length])?;
                    }
                    CollisionShape::Capsule {
                        radius: *radius,
                        length: *length,
                    }
                }
                urdf_rs::Geometry::Sphere { radius } => {
                    positive("sphere radius", &[*radius])?;
                    CollisionShape::Sphere { radius: *radius }
                }
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    let scale = scale
                        .map(|s| Vector3::from(s.0))
                        .unwrap_or(Vector3::repeat(1.0));
                    let path = self.resolve_mesh(filename);
                    if path.is_none() {
                        self.warnings.push(format!(
                            "{element}: mesh `{filename}` not found; kept as an unresolved mesh"
                        ));
                    }
                    CollisionShape::Mesh {
                        uri: filename.clone(),
                        path,
                        scale,
                    }
                }
            };
            let origin = self.origin(&c.origin, || format!("{element} <origin>"))?;
            out.push(Collision {
                name: c.name.clone(),
                origin,
                shape,
            });
        }
        Ok(out)
    }

    /// The file a mesh URI names, if it exists.
    fn resolve_mesh(&self, uri: &str) -> Option<PathBuf> {
        let mut candidates: Vec<PathBuf> = Vec::new();
        if let Some(rest) = uri.strip_prefix("package://") {
            let (package, relative) = rest.split_once('/')?;
            for (name, dir) in &self.options.package_dirs {
                if name == package {
                    candidates.push(dir.join(relative));
                }
            }
            if let Some(base) = self.base_dir {
                for ancestor in base.ancestors() {
                    if ancestor.file_name().and_then(|n| n.to_str()) == Some(package) {
                        candidates.push(ancestor.join(relative));
                    }
                    candidates.push(ancestor.join(package).join(relative));
                }
            }
        } else {
            let p = Path::new(uri.strip_prefix("file://").unwrap_or(uri));
            if p.is_absolute() {
                candidates.push(p.to_path_buf());
            } else if let Some(base) = self.base_dir {
                candidates.push(base.join(p));
            }
        }
        candidates.into_iter().find(|p| p.is_file())
    }
}

/// A URDF `<origin>` as an isometry (R = Rz(yaw) Ry(pitch) Rx(roll)).
fn pose_to_isometry(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

// ---------------------------------------------------------------------------
// Diagnosis of files urdf-rs rejects.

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
fn diagnose(text: &str, path: &Path, message: &str) -> Error {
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
