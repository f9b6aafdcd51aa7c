//! The tree and the arm chain of a parsed URDF: unique link and joint names, every
//! reference defined, one parent joint per link, no cycle, one root; then the chain from
//! the requested base to the TCP, which of its joints move the arm (and which arm body
//! each moves), and the flange after the last of them.

use std::collections::HashMap;

use super::Loader;
use crate::error::{Error, Result};
use crate::model::ChainSpec;

/// Name → index of a URDF's links or joints.
type NameIndex<'r> = HashMap<&'r str, usize>;

/// The names and the parent relation of a URDF's links and joints (indices into
/// `robot.links` and `robot.joints`).
pub(super) struct Tree<'r> {
    /// Link name → index.
    pub(super) link_index: NameIndex<'r>,
    /// Link name → the joint whose child it is.
    pub(super) parent_joint: NameIndex<'r>,
    /// Link name → the joints whose parent it is, in file order.
    pub(super) children: HashMap<&'r str, Vec<usize>>,
}

/// The arm chain: the arm body (1-based) each moving joint on the path from the base to
/// the TCP moves.
pub(super) struct Chain {
    /// Joint index → arm body.
    pub(super) body_of_joint: HashMap<usize, usize>,
    /// Number of moving arm joints.
    pub(super) dof: usize,
}

impl<'r> Loader<'r> {
    /// The tree: names, references, parents, no cycle, one root.
    pub(super) fn tree(&self) -> Result<Tree<'r>> {
        let (link_index, joint_index) = self.unique_names()?;
        let (parent_joint, children) = self.parents(&link_index)?;
        self.check_mimics(&joint_index)?;
        self.check_acyclic(&parent_joint)?;
        self.check_one_root(&parent_joint)?;
        Ok(Tree {
            link_index,
            parent_joint,
            children,
        })
    }

    /// Link name → index and joint name → index, with no two links and no two joints
    /// of one name.
    fn unique_names(&self) -> Result<(NameIndex<'r>, NameIndex<'r>)> {
        let robot = self.robot;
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
        Ok((link_index, joint_index))
    }

    /// Every `<mimic>` names a defined joint.
    fn check_mimics(&self, joint_index: &NameIndex<'r>) -> Result<()> {
        for j in &self.robot.joints {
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
        Ok(())
    }

    /// The parent relation: child link → joint, parent link → joints; per joint in file
    /// order, its links are defined, a link is not its own parent and has at most one
    /// parent joint.
    fn parents(
        &self,
        link_index: &NameIndex<'r>,
    ) -> Result<(NameIndex<'r>, HashMap<&'r str, Vec<usize>>)> {
        let robot = self.robot;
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
        Ok((parent_joint, children))
    }

    /// No cycle: walking up from every link reaches a root.
    fn check_acyclic(&self, parent_joint: &NameIndex<'r>) -> Result<()> {
        let robot = self.robot;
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
        Ok(())
    }

    /// Exactly one link has no parent joint.
    fn check_one_root(&self, parent_joint: &NameIndex<'r>) -> Result<()> {
        let roots: Vec<&str> = self
            .robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !parent_joint.contains_key(n))
            .collect();
        if roots.len() == 1 {
            return Ok(());
        }
        Err(Error::Topology {
            path: self.path(),
            element: "<robot>".into(),
            message: format!(
                "{} root links ({}); the links must form one tree",
                roots.len(),
                roots.join(", ")
            ),
        })
    }

    /// The arm chain of `spec`: its links exist, the TCP is below the base, the flange on
    /// the path between them, and every moving joint on the path before the flange (none
    /// a mimic joint) moves the next arm body.
    pub(super) fn chain(&self, spec: &ChainSpec, tree: &Tree<'r>) -> Result<Chain> {
        let (path_joints, path_links) = self.path_to_tcp(spec, tree)?;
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
            let j = &self.robot.joints[ji];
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
        Ok(Chain { body_of_joint, dof })
    }

    /// The joints and links on the path from the base to the TCP, base first (the chain's
    /// links must exist and the TCP be below the base).
    fn path_to_tcp<'s>(
        &self,
        spec: &'s ChainSpec,
        tree: &Tree<'r>,
    ) -> Result<(Vec<usize>, Vec<&'s str>)>
    where
        'r: 's,
    {
        for (what, link) in [
            ("chain base", &spec.base),
            ("chain flange", &spec.flange),
            ("chain TCP", &spec.tcp),
        ] {
            if !tree.link_index.contains_key(link.as_str()) {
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
            let Some(&ji) = tree.parent_joint.get(cur) else {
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
            cur = self.robot.joints[ji].parent.link.as_str();
            path_links.push(cur);
        }
        path_joints.reverse();
        path_links.reverse();
        Ok((path_joints, path_links))
    }
}
