//! The scene and physics settings of the rapier plant and the hand-held
//! source: [`RapierPlantConfig`] (physics step, solver, armature, contacts)
//! with the scene it describes — the [`TableConfig`], fixed boxes
//! ([`Fixture`]), free boxes ([`BoxObject`]) — and the gripper's finger
//! motion and grasp detection ([`GripperConfig`]), with their validation.
//!
//! Plain data (nalgebra and `serde` only, nothing of rapier): every pose and
//! vector is in the base frame (z up), in SI units.

use nalgebra::{Isometry3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use space_core::Pose;

use crate::{Error, Result};

/// The table: a fixed box whose top surface is at [`TableConfig::top_height`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TableConfig {
    /// Height of the table's top surface in the base frame, m. Default 0
    /// (the robot base stands on the table).
    pub top_height: f64,
    /// Full edge lengths of the table top box (x, y, thickness), m.
    /// Default 1.4 × 1.2 × 0.05.
    pub size: Vector3<f64>,
    /// Centre of the table top in the base frame's x–y plane, m. Default
    /// (0.4, 0): the table spans x ∈ [−0.3, 1.1], y ∈ [−0.6, 0.6].
    pub center_xy: Vector2<f64>,
    /// Coulomb friction coefficient of the table surface. Default 1.0.
    pub friction: f64,
    /// Depth of the floor below the table top, m (> the table's thickness).
    /// Default 0.75. The floor is an unbounded fixed plane (a rapier
    /// half-space, so nothing tunnels through it) with the table's
    /// friction: an object pushed off the table lands on it and stays in
    /// the world.
    pub floor_below: f64,
}

impl Default for TableConfig {
    fn default() -> Self {
        Self {
            top_height: 0.0,
            size: Vector3::new(1.4, 1.2, 0.05),
            center_xy: Vector2::new(0.4, 0.0),
            friction: 1.0,
            floor_below: 0.75,
        }
    }
}

impl TableConfig {
    /// Pose of the table top box's centre in the base frame (axis-aligned,
    /// its top face at [`TableConfig::top_height`]).
    pub(crate) fn pose(&self) -> Isometry3<f64> {
        Isometry3::translation(
            self.center_xy.x,
            self.center_xy.y,
            self.top_height - self.size.z / 2.0,
        )
    }

    /// Height of the floor in the base frame, m.
    pub fn floor_height(&self) -> f64 {
        self.top_height - self.floor_below
    }

    fn check(&self) -> Result<()> {
        let ok = self.top_height.is_finite()
            && self.size.iter().all(|s| s.is_finite() && *s > 0.0)
            && self.center_xy.iter().all(|c| c.is_finite())
            && self.friction.is_finite()
            && self.friction >= 0.0
            && self.floor_below.is_finite()
            && self.floor_below > self.size.z
            && self.floor_below <= 10.0;
        if ok {
            return Ok(());
        }
        Err(invalid(
            "table",
            format!("{self:?}"),
            "height and centre finite, sizes > 0, friction ≥ 0, floor below the \
             table's underside and at most 10 m down",
        ))
    }
}

/// A free box in the scene (a uniform-density solid cuboid).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BoxObject {
    /// A name for reports.
    pub name: String,
    /// Full edge lengths, m. Default 5 cm cube.
    pub size: Vector3<f64>,
    /// Mass, kg (> 0). Default 0.1.
    pub mass: f64,
    /// Start pose of the box centre in the base frame (restored by
    /// [`JointPlant::reset`](crate::plant::JointPlant::reset)). Default:
    /// resting on a table at z = 0, 0.5 m in front of the base.
    pub pose: Pose,
    /// Coulomb friction coefficient. Default 1.0. Contacts with an object
    /// use the smaller of the two surfaces' coefficients, so a slippery
    /// object stays slippery on a grippy table.
    pub friction: f64,
    /// Restitution (bounciness) in [0, 1]. Default 0: objects do not bounce.
    pub restitution: f64,
    /// Linear velocity damping, 1/s (rapier's `linear_damping`: velocity
    /// decays as `exp(−d t)` besides contacts). Default 0. A soft, limp
    /// object (a doll) gets a few per second.
    pub linear_damping: f64,
    /// Angular velocity damping, 1/s. Default 0.
    pub angular_damping: f64,
}

impl Default for BoxObject {
    fn default() -> Self {
        Self::cube("box", 0.05, 0.1, Vector3::new(0.5, 0.0, 0.0))
    }
}

impl BoxObject {
    /// A cube of edge `edge` (m) and `mass` (kg) resting with its bottom face
    /// centred at `bottom_center` (base frame, m), axis-aligned, friction 1.
    #[must_use]
    pub fn cube(name: &str, edge: f64, mass: f64, bottom_center: Vector3<f64>) -> Self {
        Self {
            name: name.to_string(),
            size: Vector3::repeat(edge),
            mass,
            pose: Pose::new(
                bottom_center + Vector3::new(0.0, 0.0, edge / 2.0),
                UnitQuaternion::identity(),
            ),
            friction: 1.0,
            restitution: 0.0,
            linear_damping: 0.0,
            angular_damping: 0.0,
        }
    }

    fn check(&self) -> Result<()> {
        let ok = self.size.iter().all(|s| s.is_finite() && *s > 0.0)
            && self.mass.is_finite()
            && self.mass > 0.0
            && self.pose.is_finite()
            && self.friction.is_finite()
            && self.friction >= 0.0
            && (0.0..=1.0).contains(&self.restitution)
            && self.linear_damping.is_finite()
            && self.linear_damping >= 0.0
            && self.angular_damping.is_finite()
            && self.angular_damping >= 0.0;
        if ok {
            return Ok(());
        }
        Err(invalid(
            "objects",
            format!("{self:?}"),
            "sizes and mass > 0, pose finite, friction and damping ≥ 0, \
             restitution in [0, 1]",
        ))
    }
}

/// A fixed box in the scene (a desk, a container wall, a tray): it never
/// moves during an episode, collides with the arm and the objects, and can be
/// moved between episodes with
/// [`RapierPlant::set_fixture_pose`](super::RapierPlant::set_fixture_pose).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Fixture {
    /// A name for reports.
    pub name: String,
    /// Full edge lengths, m. Default 0.1 m cube.
    pub size: Vector3<f64>,
    /// Pose of the box centre in the base frame. Default: identity.
    pub pose: Pose,
    /// Coulomb friction coefficient. Default 0.8.
    pub friction: f64,
    /// Restitution in [0, 1]. Default 0.
    pub restitution: f64,
}

impl Default for Fixture {
    fn default() -> Self {
        Self {
            name: "fixture".into(),
            size: Vector3::repeat(0.1),
            pose: Pose::identity(),
            friction: 0.8,
            restitution: 0.0,
        }
    }
}

impl Fixture {
    /// An axis-aligned box of full edge lengths `size` (m) whose bottom face
    /// is centred at `bottom_center` (base frame, m), friction 0.8.
    #[must_use]
    pub fn on(name: &str, size: Vector3<f64>, bottom_center: Vector3<f64>) -> Self {
        Self {
            name: name.into(),
            size,
            pose: Pose::new(
                bottom_center + Vector3::new(0.0, 0.0, size.z / 2.0),
                UnitQuaternion::identity(),
            ),
            ..Default::default()
        }
    }

    fn check(&self) -> Result<()> {
        let ok = self.size.iter().all(|s| s.is_finite() && *s > 0.0)
            && self.pose.is_finite()
            && self.friction.is_finite()
            && self.friction >= 0.0
            && (0.0..=1.0).contains(&self.restitution);
        if ok {
            return Ok(());
        }
        Err(invalid(
            "fixtures",
            format!("{self:?}"),
            "sizes > 0, pose finite, friction ≥ 0, restitution in [0, 1]",
        ))
    }
}

/// The parallel gripper's finger motion and grasp detection (see the
/// [module docs](super#gripper-and-grasping)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GripperConfig {
    /// Time constant of the first-order finger motion towards the target
    /// opening, s. Default 0.05.
    pub time_constant: f64,
    /// Largest rate of change of the opening (both fingers together), m/s.
    /// Default 0.15 (an 8 cm stroke in about 0.6 s).
    pub max_speed: f64,
    /// A finger pad within this distance of an object's face counts as
    /// touching it, m. Default 0.002.
    pub contact_tolerance: f64,
    /// Deepest a finger pad may sit inside the object's face it touches for
    /// a grasp to start, m. Default 0.001: contacts are soft constraints, so
    /// a pad pressing a box sits a fraction of a millimetre inside it; a pad
    /// deeper than this is not touching the face but cutting through the
    /// box (a box wider than the opening, or the fingers placed around it
    /// from inside), and no grasp starts.
    pub max_pad_penetration: f64,
    /// Least overlap of the finger pads and the object along the pads'
    /// width and length (TCP x and z), m. Default 0.005.
    pub min_pad_overlap: f64,
    /// Largest angle between the finger axis and the nearest box face
    /// normal for the fingers to close flat on the faces, rad. Default 0.35
    /// (20°).
    pub max_misalignment: f64,
    /// The grasp is released when the target opening exceeds the held
    /// opening by this much, m. Default 0.002.
    pub release_margin: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            time_constant: 0.05,
            max_speed: 0.15,
            contact_tolerance: 0.002,
            max_pad_penetration: 0.001,
            min_pad_overlap: 0.005,
            max_misalignment: 0.35,
            release_margin: 0.002,
        }
    }
}

impl GripperConfig {
    fn check(&self) -> Result<()> {
        let ok = self.time_constant.is_finite()
            && self.time_constant >= 0.0
            && self.max_speed.is_finite()
            && self.max_speed > 0.0
            && [
                self.contact_tolerance,
                self.max_pad_penetration,
                self.min_pad_overlap,
                self.release_margin,
            ]
            .iter()
            .all(|v| v.is_finite() && (0.0..0.05).contains(v))
            && self.max_misalignment.is_finite()
            && (0.0..=std::f64::consts::FRAC_PI_4).contains(&self.max_misalignment);
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidParameter {
                name: "gripper",
                value: format!("{self:?}"),
                reason: "time constant ≥ 0, speed > 0, tolerances in [0, 0.05) m, \
                         misalignment in [0, π/4] rad"
                    .into(),
            })
        }
    }
}

/// Settings of the rapier plant. Every field has a default (see
/// [`RapierPlantConfig::default`]); SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RapierPlantConfig {
    /// Physics step, s. Default 0.001 (1 kHz).
    pub dt: f64,
    /// Gravity in the base frame, m/s². Default (0, 0, −9.81).
    pub gravity: Vector3<f64>,
    /// Solver substeps per physics step (rapier's `num_solver_iterations`:
    /// rapier 0.36 splits each step into that many substeps and rebuilds the
    /// multibody's mass matrix in each, so the cost grows about linearly).
    /// Default 1: one solve per 1 ms step, as MuJoCo at 1 kHz.
    pub solver_substeps: usize,
    /// Gauss–Seidel iterations per substep over the constraints (contacts,
    /// joint friction, joint limits; rapier's `num_internal_pgs_iterations`).
    /// Default 4.
    pub solver_iterations: usize,
    /// Rotor armature per joint, kg·m² (added to the joint-space mass
    /// matrix diagonal; not in the nominal model). Empty (the default): the
    /// FR3 Menagerie values for a 7-joint arm (0.195 on joints 1–4, 0.074 on
    /// 5–7), otherwise 0.1 on all joints but the last three and 0.05 on those
    /// (the wrist). Otherwise one entry per joint.
    pub armature: Vec<f64>,
    /// The table, or `None` for no table. Default: [`TableConfig::default`].
    pub table: Option<TableConfig>,
    /// Free boxes. Default none.
    pub objects: Vec<BoxObject>,
    /// Fixed boxes (desk, containers, trays). Default none.
    pub fixtures: Vec<Fixture>,
    /// The gripper's finger motion and grasp detection.
    pub gripper: GripperConfig,
    /// Coulomb friction coefficient of the arm's and gripper's collision
    /// shapes. Default 1.0.
    pub arm_friction: f64,
    /// rapier's contact recycling: a contact pair whose relative pose moved
    /// less than this since its last full update keeps its old contact
    /// points and normals, m. Default 0 (off): rapier's own default of 5 cm
    /// is far too coarse for a gripper a few millimetres from an object (a
    /// stale normal pushes on a finger still a centimetre away) and skips
    /// the per-step joint contact filtering a grasp relies on.
    pub contact_recycle_distance: f64,
    /// Natural frequency of rapier's soft contact constraints, Hz (rapier's
    /// `contact_softness` and `static_contact_softness`). Default 500.
    /// rapier's own defaults (30 Hz, 60 Hz against a fixed body, damping
    /// ratio 10) are springs whose stiffness scales with the contact's
    /// effective mass: a 100 g box under the arm's servo force (a few
    /// hundred newtons at the command clip) sank 7–20 mm into the table,
    /// far enough to be squeezed through it. At 500 Hz and damping ratio 1
    /// the same pushes sink it by at most about 3 mm (its tilted edge; flat
    /// under a millimetre), measured in `tests/contacts_hold.rs`; 250 Hz
    /// still let it sink 4 mm.
    pub contact_frequency: f64,
    /// Damping ratio of the soft contact constraints. Default 1.
    pub contact_damping_ratio: f64,
    /// Continuous collision detection. Default `false`: at 1 kHz with
    /// rapier's 2 cm speculative contacts, tunnelling needs 20 m/s, far
    /// beyond the arm's and the objects' speeds; CCD only costs time.
    pub ccd: bool,
}

impl Default for RapierPlantConfig {
    fn default() -> Self {
        Self {
            dt: 0.001,
            gravity: Vector3::new(0.0, 0.0, -crate::model::dynamics::STANDARD_GRAVITY),
            solver_substeps: 1,
            solver_iterations: 4,
            armature: Vec::new(),
            table: Some(TableConfig::default()),
            objects: Vec::new(),
            fixtures: Vec::new(),
            gripper: GripperConfig::default(),
            arm_friction: 1.0,
            contact_recycle_distance: 0.0,
            contact_frequency: 500.0,
            contact_damping_ratio: 1.0,
            ccd: false,
        }
    }
}

/// An [`Error::InvalidParameter`] for config field `name`.
fn invalid(name: &'static str, value: String, reason: &str) -> Error {
    Error::InvalidParameter {
        name,
        value,
        reason: reason.into(),
    }
}

impl RapierPlantConfig {
    /// The armature used for an `n`-joint arm, kg·m² (see
    /// [`RapierPlantConfig::armature`]).
    pub fn armature_for(&self, n: usize) -> Vec<f64> {
        if !self.armature.is_empty() {
            return self.armature.clone();
        }
        if n == 7 {
            return vec![0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074];
        }
        (0..n)
            .map(|i| if i + 3 >= n { 0.05 } else { 0.1 })
            .collect()
    }

    /// Validates every setting for an `n`-joint arm (the first problem found
    /// is the error): the physics step and solver, the armature, contacts,
    /// then the table, objects, fixtures and gripper.
    pub(crate) fn check(&self, n: usize) -> Result<()> {
        self.check_solver()?;
        self.check_armature(n)?;
        self.check_contacts()?;
        if let Some(t) = &self.table {
            t.check()?;
        }
        for o in &self.objects {
            o.check()?;
        }
        for f in &self.fixtures {
            f.check()?;
        }
        self.gripper.check()
    }

    fn check_solver(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.01) {
            return Err(invalid(
                "dt",
                self.dt.to_string(),
                "the physics step must be in (0, 0.01] s",
            ));
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return Err(invalid(
                "gravity",
                format!("{:?}", self.gravity),
                "must be finite",
            ));
        }
        if !(1..=64).contains(&self.solver_substeps) {
            return Err(invalid(
                "solver_substeps",
                self.solver_substeps.to_string(),
                "must be in [1, 64]",
            ));
        }
        if !(1..=200).contains(&self.solver_iterations) {
            return Err(invalid(
                "solver_iterations",
                self.solver_iterations.to_string(),
                "must be in [1, 200]",
            ));
        }
        Ok(())
    }

    fn check_armature(&self, n: usize) -> Result<()> {
        if !self.armature.is_empty() && self.armature.len() != n {
            return Err(invalid(
                "armature",
                format!("{:?}", self.armature),
                &format!("needs one entry per joint ({n}) or none"),
            ));
        }
        if !self
            .armature
            .iter()
            .all(|a| a.is_finite() && (0.0..=100.0).contains(a))
        {
            return Err(invalid(
                "armature",
                format!("{:?}", self.armature),
                "entries must be in [0, 100] kg·m²",
            ));
        }
        Ok(())
    }

    fn check_contacts(&self) -> Result<()> {
        if !(self.contact_recycle_distance.is_finite()
            && (0.0..=0.1).contains(&self.contact_recycle_distance))
        {
            return Err(invalid(
                "contact_recycle_distance",
                self.contact_recycle_distance.to_string(),
                "must be in [0, 0.1] m",
            ));
        }
        if !(self.contact_frequency.is_finite() && (1.0..=1.0e5).contains(&self.contact_frequency))
        {
            return Err(invalid(
                "contact_frequency",
                self.contact_frequency.to_string(),
                "must be in [1, 1e5] Hz",
            ));
        }
        if !(self.contact_damping_ratio.is_finite()
            && (0.0..=100.0).contains(&self.contact_damping_ratio))
        {
            return Err(invalid(
                "contact_damping_ratio",
                self.contact_damping_ratio.to_string(),
                "must be in [0, 100]",
            ));
        }
        if !(self.arm_friction.is_finite() && self.arm_friction >= 0.0) {
            return Err(invalid(
                "arm_friction",
                self.arm_friction.to_string(),
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-12;

    #[test]
    fn default_armature_is_menagerie_on_seven_joints_and_wrist_split_otherwise() {
        let c = RapierPlantConfig::default();
        assert_eq!(
            c.armature_for(7),
            [0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074]
        );
        assert_eq!(c.armature_for(6), [0.1, 0.1, 0.1, 0.05, 0.05, 0.05]);
        assert_eq!(c.armature_for(2), [0.05, 0.05]);
        let own = RapierPlantConfig {
            armature: vec![0.3; 6],
            ..Default::default()
        };
        assert_eq!(own.armature_for(6), [0.3; 6]);
        // The wrong length is refused by the check, not silently resized.
        assert!(own.check(7).is_err());
        assert!(own.check(6).is_ok());
    }

    #[test]
    fn default_table_top_is_at_the_base_and_spans_the_documented_area() {
        let t = TableConfig::default();
        let p = t.pose();
        // Top face at z = top_height, sides at the documented x and y.
        assert!((p.translation.z + t.size.z / 2.0 - 0.0).abs() < EPS);
        assert!((p.translation.x - t.size.x / 2.0 - (-0.3)).abs() < EPS);
        assert!((p.translation.x + t.size.x / 2.0 - 1.1).abs() < EPS);
        assert!((p.translation.y + t.size.y / 2.0 - 0.6).abs() < EPS);
        assert!(p.rotation.angle().abs() < EPS);
        let raised = TableConfig {
            top_height: 0.2,
            ..TableConfig::default()
        };
        assert!((raised.pose().translation.z - (0.2 - 0.025)).abs() < EPS);
    }

    #[test]
    fn boxes_rest_on_their_bottom_centre() {
        let b = BoxObject::cube("c", 0.04, 0.2, Vector3::new(0.5, 0.1, 0.3));
        assert!((b.pose.position - Vector3::new(0.5, 0.1, 0.32)).norm() < EPS);
        let f = Fixture::on(
            "desk",
            Vector3::new(0.3, 0.4, 0.1),
            Vector3::new(0.6, 0.0, 0.0),
        );
        assert!((f.pose.position - Vector3::new(0.6, 0.0, 0.05)).norm() < EPS);
        assert!((f.friction - 0.8).abs() < EPS);
    }

    #[test]
    fn check_names_the_first_bad_setting() {
        let name = |c: &RapierPlantConfig| match c.check(7) {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("{other:?}"),
        };
        assert!(RapierPlantConfig::default().check(7).is_ok());
        let mut c = RapierPlantConfig {
            dt: 0.0,
            solver_iterations: 0,
            ..Default::default()
        };
        assert_eq!(name(&c), "dt");
        c.dt = 0.001;
        assert_eq!(name(&c), "solver_iterations");
        c.solver_iterations = 4;
        c.objects.push(BoxObject {
            mass: -1.0,
            ..Default::default()
        });
        assert_eq!(name(&c), "objects");
        c.objects.clear();
        c.gripper.max_misalignment = 1.0; // > π/4
        assert_eq!(name(&c), "gripper");
        c.gripper = GripperConfig::default();
        c.table = Some(TableConfig {
            friction: f64::NAN,
            ..Default::default()
        });
        assert_eq!(name(&c), "table");
    }
}
