//! The nominal rigid-body model of an arm, as a controller on a real robot
//! has it: forward kinematics, geometric Jacobians, the joint-space mass
//! matrix, gravity torque and the Coriolis/centrifugal term.
//!
//! [`NominalModel<N>`] is fixed-size: `N` is the number of arm joints (7 for
//! the FR3, 6 for the UR5), every vector and matrix is an `nalgebra`
//! `SVector`/`SMatrix`, and no method allocates on the heap (all work arrays
//! are `[_; N]` on the stack), so it can run inside a 1 kHz control tick.
//!
//! Frames: everything is in the chain's base frame ([`crate::model`]), with
//! gravity `(0, 0, −9.81)` m/s² in it unless set otherwise. Jacobian rows are
//! `[linear velocity of the frame origin; angular velocity]`, both in the base
//! frame.
//!
//! Algorithms: forward kinematics by composing joint transforms; Jacobian
//! columns `[z × (p − o); z]` (revolute) and `[z; 0]` (prismatic); the mass
//! matrix by the composite-rigid-body method (base-frame composite inertias
//! of the subtrees, O(N²)); gravity torque from the subtrees' mass moments
//! (O(N)); Coriolis torques and full inverse dynamics by the recursive
//! Newton–Euler algorithm (body frames, gravity as a base acceleration).
//! The tests check the mass matrix against RNEA columns, gravity against the
//! gradient of the potential energy and Coriolis against the Lagrangian
//! form `Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q`.

use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Unit, Vector3};
use space_core::Pose;

use super::{joint_motion, FrameRef, JointKind, JointLimits, RobotModel};
use crate::error::{Error, Result};

/// The FR3's nominal model (7 joints).
pub type Fr3Nominal = NominalModel<7>;
/// The UR5's nominal model (6 joints).
pub type Ur5Nominal = NominalModel<6>;

/// Whether the nominal model carries the gripper's mass.
///
/// A controller's nominal model includes the gripper but never a payload
/// (docs/controllers.md), so a payload shows up as sag.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GripperInertia {
    /// The links below the flange (hand, fingers at their reference
    /// positions, TCP) are folded into the last arm body.
    #[default]
    Included,
    /// The bare arm: links below the flange carry no mass.
    Excluded,
}

/// Standard gravity, m/s².
pub const STANDARD_GRAVITY: f64 = 9.81;

/// The nominal model of an `N`-joint serial arm (see the [module docs](self)).
///
/// Rigid bodies only: no rotor armature, joint friction or damping (a
/// controller's nominal model has none of these; the plant may).
#[derive(Clone, Debug, PartialEq)]
pub struct NominalModel<const N: usize> {
    name: String,
    /// Joint `i`'s frame in body `i`'s frame at zero joint position.
    origin: [Isometry3<f64>; N],
    origin_rot: [Matrix3<f64>; N],
    origin_pos: [Vector3<f64>; N],
    /// Unit axes in the joint frames.
    axis: [Unit<Vector3<f64>>; N],
    kind: [JointKind; N],
    /// Body `i + 1`'s mass, kg.
    mass: [f64; N],
    /// Body `i + 1`'s COM in its frame, m.
    com: [Vector3<f64>; N],
    /// Body `i + 1`'s inertia about its COM, its axes, kg·m².
    inertia: [Matrix3<f64>; N],
    flange: FrameRef,
    tcp: FrameRef,
    gravity: Vector3<f64>,
    gripper: GripperInertia,
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
    velocity: SVector<f64, N>,
    effort: SVector<f64, N>,
}

/// Base-frame kinematics of every body at one configuration.
struct Kinematics<const N: usize> {
    /// Body `i + 1`'s rotation in the base frame.
    rot: [Matrix3<f64>; N],
    /// Body `i + 1`'s origin in the base frame (on joint `i`'s axis).
    pos: [Vector3<f64>; N],
}

impl<const N: usize> NominalModel<N> {
    /// Builds the nominal model of `model` (which must have `N` arm joints).
    pub fn from_model(model: &RobotModel, gripper: GripperInertia) -> Result<Self> {
        if model.dof() != N {
            return Err(Error::DofMismatch {
                robot: model.name.clone(),
                expected: N,
                found: model.dof(),
            });
        }
        let j = |i: usize| &model.joints[i];
        let origin: [Isometry3<f64>; N] = std::array::from_fn(|i| j(i).origin);
        let mut mass = [0.0; N];
        let mut com = [Vector3::zeros(); N];
        let mut inertia = [Matrix3::zeros(); N];
        for i in 0..N {
            if let Some(b) = model.body_inertial(i + 1, gripper) {
                mass[i] = b.mass;
                com[i] = b.com;
                inertia[i] = b.inertia;
            }
        }
        let limit = |f: fn(&JointLimits) -> f64| SVector::<f64, N>::from_fn(|i, _| f(&j(i).limits));
        Ok(Self {
            name: model.name.clone(),
            origin,
            origin_rot: std::array::from_fn(|i| *origin[i].rotation.to_rotation_matrix().matrix()),
            origin_pos: std::array::from_fn(|i| origin[i].translation.vector),
            axis: std::array::from_fn(|i| j(i).axis),
            kind: std::array::from_fn(|i| j(i).kind),
            mass,
            com,
            inertia,
            flange: model.flange,
            tcp: model.tcp,
            gravity: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY),
            gripper,
            lower: limit(|l| l.lower),
            upper: limit(|l| l.upper),
            velocity: limit(|l| l.velocity),
            effort: limit(|l| l.effort),
        })
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether the gripper's mass is included.
    pub fn gripper_inertia(&self) -> GripperInertia {
        self.gripper
    }

    /// Gravity in the base frame, m/s².
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// Sets gravity in the base frame, m/s² (e.g. for a tilted mount).
    pub fn set_gravity(&mut self, gravity: Vector3<f64>) {
        self.gravity = gravity;
    }

    /// The flange frame.
    pub fn flange(&self) -> FrameRef {
        self.flange
    }

    /// The TCP frame.
    pub fn tcp(&self) -> FrameRef {
        self.tcp
    }

    /// Lower position limits, rad (or m).
    pub fn lower_limits(&self) -> SVector<f64, N> {
        self.lower
    }

    /// Upper position limits, rad (or m).
    pub fn upper_limits(&self) -> SVector<f64, N> {
        self.upper
    }

    /// Velocity limits, rad/s (or m/s).
    pub fn velocity_limits(&self) -> SVector<f64, N> {
        self.velocity
    }

    /// Effort limits, N·m (or N).
    pub fn effort_limits(&self) -> SVector<f64, N> {
        self.effort
    }

    /// Mass of the moving bodies (with the gripper if included), kg.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Mass of body `i + 1` (moved by joint `i`), kg.
    pub fn body_mass(&self, i: usize) -> f64 {
        self.mass[i]
    }

    /// Centre of mass of body `i + 1`, m, in that body's frame.
    pub fn body_com(&self, i: usize) -> Vector3<f64> {
        self.com[i]
    }

    /// Inertia tensor of body `i + 1` about its COM, kg·m², in its axes.
    pub fn body_inertia(&self, i: usize) -> Matrix3<f64> {
        self.inertia[i]
    }

    /// Joint `i`'s transform from body `i` to body `i + 1` at position `qi`:
    /// (rotation, origin of body `i + 1` in body `i`'s frame).
    #[inline]
    fn joint_transform(&self, i: usize, qi: f64) -> (Matrix3<f64>, Vector3<f64>) {
        if self.kind[i].is_rotational() {
            let r = nalgebra::Rotation3::from_axis_angle(&self.axis[i], qi);
            (self.origin_rot[i] * r.matrix(), self.origin_pos[i])
        } else {
            (
                self.origin_rot[i],
                self.origin_pos[i] + self.origin_rot[i] * (self.axis[i].into_inner() * qi),
            )
        }
    }

    fn kinematics(&self, q: &SVector<f64, N>) -> Kinematics<N> {
        let mut rot = [Matrix3::identity(); N];
        let mut pos = [Vector3::zeros(); N];
        let mut r_prev = Matrix3::identity();
        let mut p_prev = Vector3::zeros();
        for i in 0..N {
            let (r, p) = self.joint_transform(i, q[i]);
            p_prev += r_prev * p;
            r_prev *= r;
            rot[i] = r_prev;
            pos[i] = p_prev;
        }
        Kinematics { rot, pos }
    }

    /// Pose of every moving body's frame (body `i + 1`, the URDF frame of
    /// joint `i`'s child link) in the base frame, as isometries.
    pub fn body_isometries(&self, q: &SVector<f64, N>) -> [Isometry3<f64>; N] {
        let mut out = [Isometry3::identity(); N];
        let mut t = Isometry3::identity();
        for i in 0..N {
            t = t * self.origin[i] * joint_motion(self.kind[i], &self.axis[i], q[i]);
            out[i] = t;
        }
        out
    }

    /// Forward kinematics to every moving link: the pose of body `i + 1`'s
    /// frame (joint `i`'s child link) in the base frame.
    pub fn link_poses(&self, q: &SVector<f64, N>) -> [Pose; N] {
        let t = self.body_isometries(q);
        std::array::from_fn(|i| Pose::from_isometry(&t[i]))
    }

    /// Pose of `frame` in the base frame, as an isometry.
    pub fn frame_isometry(&self, q: &SVector<f64, N>, frame: &FrameRef) -> Isometry3<f64> {
        if frame.body == 0 {
            return frame.offset;
        }
        let mut t = Isometry3::identity();
        for i in 0..frame.body.min(N) {
            t = t * self.origin[i] * joint_motion(self.kind[i], &self.axis[i], q[i]);
        }
        t * frame.offset
    }

    /// Pose of `frame` (any link rigidly attached to an arm body, see
    /// [`RobotModel::frame`]) in the base frame.
    pub fn frame_pose(&self, q: &SVector<f64, N>, frame: &FrameRef) -> Pose {
        Pose::from_isometry(&self.frame_isometry(q, frame))
    }

    /// Pose of the TCP in the base frame.
    pub fn tcp_pose(&self, q: &SVector<f64, N>) -> Pose {
        self.frame_pose(q, &self.tcp)
    }

    /// Pose of the flange in the base frame.
    pub fn flange_pose(&self, q: &SVector<f64, N>) -> Pose {
        self.frame_pose(q, &self.flange)
    }

    /// Geometric Jacobian of `frame`: rows `[v; ω]`, the linear velocity of
    /// the frame's origin and the angular velocity, both in the base frame,
    /// per unit joint velocity. Columns of joints that do not move the
    /// frame are zero.
    pub fn jacobian(&self, q: &SVector<f64, N>, frame: &FrameRef) -> SMatrix<f64, 6, N> {
        let k = self.kinematics(q);
        self.jacobian_from(&k, frame)
    }

    fn jacobian_from(&self, k: &Kinematics<N>, frame: &FrameRef) -> SMatrix<f64, 6, N> {
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        if frame.body == 0 {
            return jac;
        }
        let b = frame.body.min(N) - 1;
        let p = k.pos[b] + k.rot[b] * frame.offset.translation.vector;
        for i in 0..=b {
            let z = k.rot[i] * self.axis[i].into_inner();
            if self.kind[i].is_rotational() {
                let v = z.cross(&(p - k.pos[i]));
                jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
                jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
            } else {
                jac.fixed_view_mut::<3, 1>(0, i).copy_from(&z);
            }
        }
        jac
    }

    /// Geometric Jacobian at the TCP (rows `[v; ω]`, base frame).
    pub fn tcp_jacobian(&self, q: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        self.jacobian(q, &self.tcp)
    }

    /// Geometric Jacobian at the flange (rows `[v; ω]`, base frame).
    pub fn flange_jacobian(&self, q: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        self.jacobian(q, &self.flange)
    }

    /// The TCP pose and its Jacobian from one kinematics pass.
    pub fn tcp_pose_and_jacobian(&self, q: &SVector<f64, N>) -> (Pose, SMatrix<f64, 6, N>) {
        let k = self.kinematics(q);
        let jac = self.jacobian_from(&k, &self.tcp);
        (self.pose_from(&k, &self.tcp), jac)
    }

    fn pose_from(&self, k: &Kinematics<N>, frame: &FrameRef) -> Pose {
        if frame.body == 0 {
            return Pose::from_isometry(&frame.offset);
        }
        let b = frame.body.min(N) - 1;
        let rot = nalgebra::UnitQuaternion::from_rotation_matrix(
            &nalgebra::Rotation3::from_matrix_unchecked(k.rot[b]),
        );
        let body = Isometry3::from_parts(k.pos[b].into(), rot);
        Pose::from_isometry(&(body * frame.offset))
    }

    /// Joint-space mass matrix `M(q)`, kg·m² (symmetric positive definite),
    /// by the composite-rigid-body method.
    pub fn mass_matrix(&self, q: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let k = self.kinematics(q);
        let mut c = [Vector3::zeros(); N];
        let mut inertia = [Matrix3::zeros(); N];
        let mut z = [Vector3::zeros(); N];
        for i in 0..N {
            c[i] = k.pos[i] + k.rot[i] * self.com[i];
            inertia[i] = k.rot[i] * self.inertia[i] * k.rot[i].transpose();
            z[i] = k.rot[i] * self.axis[i].into_inner();
        }
        let mut m = SMatrix::<f64, N, N>::zeros();
        for j in 0..N {
            let o = k.pos[j];
            // Composite of bodies j+1..N (0-based j..N-1) about o.
            let mut mass = 0.0;
            let mut first = Vector3::zeros(); // Σ m (c − o)
            let mut i_o = Matrix3::zeros(); // inertia about o
            for b in j..N {
                let r = c[b] - o;
                mass += self.mass[b];
                first += self.mass[b] * r;
                i_o += inertia[b]
                    + self.mass[b] * (Matrix3::identity() * r.norm_squared() - r * r.transpose());
            }
            // Momentum of the composite for a unit velocity of joint j:
            // linear h, angular l about o.
            let (h, l) = if self.kind[j].is_rotational() {
                (z[j].cross(&first), i_o * z[j])
            } else {
                (z[j] * mass, first.cross(&z[j]))
            };
            for i in 0..=j {
                let value = if self.kind[i].is_rotational() {
                    z[i].dot(&(l + (o - k.pos[i]).cross(&h)))
                } else {
                    z[i].dot(&h)
                };
                m[(i, j)] = value;
                m[(j, i)] = value;
            }
        }
        m
    }

    /// Recursive Newton–Euler: the joint torques for `q, q̇, q̈` with the
    /// base accelerating at `base_acc` (base frame; `−gravity` adds gravity).
    fn rnea(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
        base_acc: Vector3<f64>,
    ) -> SVector<f64, N> {
        let mut rot = [Matrix3::identity(); N];
        let mut pos = [Vector3::zeros(); N];
        let mut force = [Vector3::zeros(); N];
        let mut torque = [Vector3::zeros(); N];
        // Body velocities/accelerations in their own frames.
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut a = base_acc;
        for i in 0..N {
            let (r, p) = self.joint_transform(i, q[i]);
            let rt = r.transpose();
            let z = self.axis[i].into_inner();
            let mut a_i = rt * (a + wd.cross(&p) + w.cross(&w.cross(&p)));
            let (w_i, wd_i) = if self.kind[i].is_rotational() {
                let w_in = rt * w;
                (
                    w_in + z * qd[i],
                    rt * wd + w_in.cross(&(z * qd[i])) + z * qdd[i],
                )
            } else {
                let w_i = rt * w;
                a_i += 2.0 * w_i.cross(&(z * qd[i])) + z * qdd[i];
                (w_i, rt * wd)
            };
            let c = self.com[i];
            let a_c = a_i + wd_i.cross(&c) + w_i.cross(&w_i.cross(&c));
            force[i] = self.mass[i] * a_c;
            torque[i] = self.inertia[i] * wd_i + w_i.cross(&(self.inertia[i] * w_i));
            rot[i] = r;
            pos[i] = p;
            w = w_i;
            wd = wd_i;
            a = a_i;
        }
        let mut tau = SVector::<f64, N>::zeros();
        let mut f_next = Vector3::zeros();
        let mut n_next = Vector3::zeros();
        for i in (0..N).rev() {
            let (f_child, n_child) = if i + 1 < N {
                let f = rot[i + 1] * f_next;
                (f, rot[i + 1] * n_next + pos[i + 1].cross(&f))
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            let f = force[i] + f_child;
            let n = torque[i] + self.com[i].cross(&force[i]) + n_child;
            let z = self.axis[i].into_inner();
            tau[i] = if self.kind[i].is_rotational() {
                n.dot(&z)
            } else {
                f.dot(&z)
            };
            f_next = f;
            n_next = n;
        }
        tau
    }

    /// Inverse dynamics `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`, N·m.
    pub fn inverse_dynamics(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        self.rnea(q, qd, qdd, -self.gravity)
    }

    /// Gravity torque `g(q)`: the joint torques that hold the arm still
    /// against gravity, N·m. (Computed from the subtrees' mass moments in
    /// one kinematics pass; equals `inverse_dynamics(q, 0, 0)`.)
    pub fn gravity_torque(&self, q: &SVector<f64, N>) -> SVector<f64, N> {
        let k = self.kinematics(q);
        let mut tau = SVector::<f64, N>::zeros();
        // Mass and first mass moment (Σ m c, base frame) of bodies j..N.
        let mut mass = 0.0;
        let mut moment = Vector3::zeros();
        for j in (0..N).rev() {
            mass += self.mass[j];
            moment += self.mass[j] * (k.pos[j] + k.rot[j] * self.com[j]);
            let z = k.rot[j] * self.axis[j].into_inner();
            // The torque holding the subtree is minus gravity's moment.
            tau[j] = if self.kind[j].is_rotational() {
                -z.dot(&(moment - mass * k.pos[j]).cross(&self.gravity))
            } else {
                -z.dot(&(mass * self.gravity))
            };
        }
        tau
    }

    /// Coriolis and centrifugal torques `C(q, q̇) q̇`, N·m.
    pub fn coriolis(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SVector<f64, N> {
        let zero = SVector::<f64, N>::zeros();
        self.rnea(q, qd, &zero, Vector3::zeros())
    }

    /// Potential energy in gravity, J, relative to the base origin:
    /// `−Σ mᵢ gᵀ cᵢ` (its gradient is [`NominalModel::gravity_torque`]).
    pub fn potential_energy(&self, q: &SVector<f64, N>) -> f64 {
        let k = self.kinematics(q);
        (0..N)
            .map(|i| -self.mass[i] * self.gravity.dot(&(k.pos[i] + k.rot[i] * self.com[i])))
            .sum()
    }

    /// Kinetic energy, J, summed body by body (`½ m |v_c|² + ½ ωᵀ I ω`),
    /// independently of [`NominalModel::mass_matrix`] (equals `½ q̇ᵀ M q̇`).
    pub fn kinetic_energy(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> f64 {
        let k = self.kinematics(q);
        let mut w = Vector3::zeros();
        let mut energy = 0.0;
        let z: [Vector3<f64>; N] = std::array::from_fn(|i| k.rot[i] * self.axis[i].into_inner());
        for b in 0..N {
            if self.kind[b].is_rotational() {
                w += z[b] * qd[b];
            }
            let c = k.pos[b] + k.rot[b] * self.com[b];
            let mut v = Vector3::zeros();
            for i in 0..=b {
                v += if self.kind[i].is_rotational() {
                    z[i].cross(&(c - k.pos[i])) * qd[i]
                } else {
                    z[i] * qd[i]
                };
            }
            let inertia = k.rot[b] * self.inertia[b] * k.rot[b].transpose();
            energy += 0.5 * self.mass[b] * v.norm_squared() + 0.5 * w.dot(&(inertia * w));
        }
        energy
    }
}
