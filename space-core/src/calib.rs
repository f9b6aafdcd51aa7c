//! Calibration motion (paper, appendix B) and the calibration run on any [`Arm`].
//!
//! The random scripted policy: a 6-D direction `ε ~ N(0, I)`; each step's
//! command is `[s_lin · ε_lin; s_ang · ε_ang]` with step sizes drawn
//! uniformly from [0.002, 0.01] m and [0.005, 0.02] rad; every 10 steps the
//! direction becomes 70 % the previous one plus 30 % fresh Gaussian noise
//! (rescaled by `1/√(0.7² + 0.3²)` so that `ε` stays `N(0, I)` in
//! distribution rather than shrinking). The arm is kept inside a workspace box:
//! a step that would leave the box has the offending components mirrored (the
//! direction too), and the orientation is kept within a cone around the
//! trajectory's start orientation the same way.
//!
//! The ablation variants draw a circle or a square as the paper does: one
//! closed planar loop per trajectory in the base's horizontal plane (x–y,
//! through the trajectory's start; z and the orientation held), scaled by a
//! factor drawn from U[0.2, 4.0] (at scale 1 a loop of K steps moves the
//! random motion's mid step size, 6 mm, per step), nothing else changed.
//! They excite the linear x and y directions only: that is what the
//! calibration-trajectory ablation measures.
//!
//! All randomness comes from the `Rng` the caller passes: same seed, same
//! commands, bit for bit.

use crate::adapter::LeastSquares;
use crate::interfaces::Arm;
use crate::{Error, Pose, RangeSpec, Result, Vec6};
use nalgebra::Vector3;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Which calibration motion to run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibPattern {
    /// The paper's random scripted policy (default).
    #[default]
    Random,
    /// A circle per trajectory in the base's horizontal plane, no rotation
    /// (ablation).
    Circle,
    /// A square per trajectory in the base's horizontal plane, no rotation
    /// (ablation).
    Square,
}

impl CalibPattern {
    /// Every pattern, in [`CalibPattern::NAMES`] order.
    pub const ALL: [CalibPattern; 3] = [Self::Random, Self::Circle, Self::Square];

    /// The patterns' names (as serialised and on the command line).
    pub const NAMES: &'static [&'static str] = &["random", "circle", "square"];

    /// The pattern's name, e.g. `"random"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::fmt::Display for CalibPattern {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for CalibPattern {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| Error::UnknownName {
                kind: "calibration pattern",
                name: s.into(),
                known: Self::NAMES.join(", "),
            })
    }
}

/// An axis-aligned box in the base frame that the TCP must stay inside.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorkspaceBox {
    /// Lower corner, base frame, m.
    pub min: Vector3<f64>,
    /// Upper corner, base frame, m.
    pub max: Vector3<f64>,
}

impl WorkspaceBox {
    /// A box of half-extents `half` (m) around `center` (base frame, m).
    pub fn around(center: Vector3<f64>, half: Vector3<f64>) -> Self {
        Self {
            min: center - half,
            max: center + half,
        }
    }

    /// True when `p` (base frame) is inside or on the box.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// Calibration hyper-parameters (defaults: the paper's). Validate with
/// [`CalibParams::check`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CalibParams {
    /// Motion pattern. Default: random.
    pub pattern: CalibPattern,
    /// Number of trajectories M. Default 10, range
    /// [`CalibParams::TRAJECTORIES`] = [1, 1000].
    pub trajectories: usize,
    /// Steps per trajectory K. Default 50, range [`CalibParams::STEPS`] =
    /// [1, 10000]; the pairs M × K (reserved up front) in
    /// [`CalibParams::PAIRS`] = [1, 1000000].
    pub steps: usize,
    /// Linear step-size range, m. Default [0.002, 0.01].
    pub lin_step: [f64; 2],
    /// Angular step-size range, rad. Default [0.005, 0.02].
    pub ang_step: [f64; 2],
    /// Steps between direction updates. Default 10.
    pub redirect_every: usize,
    /// Share of the previous direction kept at an update. Default 0.7.
    pub keep: f64,
    /// Scale range of the circle and square variants (dimensionless: 1 is a
    /// loop of `steps` steps of the mid linear step size). Default [0.2, 4.0].
    pub shape_scale: [f64; 2],
    /// Largest orientation deviation from each trajectory's start, rad. Default 0.6.
    pub max_tilt: f64,
    /// Workspace box, base frame; `None` = a box of ±0.15 m around each
    /// trajectory's start position. Default `None`.
    pub workspace: Option<WorkspaceBox>,
}

impl Default for CalibParams {
    fn default() -> Self {
        Self {
            pattern: CalibPattern::Random,
            trajectories: 10,
            steps: 50,
            lin_step: [0.002, 0.01],
            ang_step: [0.005, 0.02],
            redirect_every: 10,
            keep: 0.7,
            shape_scale: [0.2, 4.0],
            max_tilt: 0.6,
            workspace: None,
        }
    }
}

/// [`CalibParams`] that passed [`CalibParams::check`]. Serialises as the
/// parameters; deserialising checks them again.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "CalibParams", into = "CalibParams")]
#[must_use = "validated parameters do nothing until a calibration motion is built with them"]
pub struct ValidCalibParams(CalibParams);

impl ValidCalibParams {
    /// The validated parameters.
    pub fn get(&self) -> &CalibParams {
        &self.0
    }
}

impl Default for ValidCalibParams {
    /// The paper's parameters ([`CalibParams::default`], valid by construction).
    fn default() -> Self {
        Self(CalibParams::default())
    }
}

impl TryFrom<CalibParams> for ValidCalibParams {
    type Error = Error;
    fn try_from(p: CalibParams) -> Result<Self> {
        p.check()
    }
}

impl From<ValidCalibParams> for CalibParams {
    fn from(v: ValidCalibParams) -> Self {
        v.0
    }
}

impl CalibParams {
    /// Valid numbers of trajectories M.
    pub const TRAJECTORIES: RangeSpec<usize> = RangeSpec::new(1, 1000);
    /// Valid numbers of steps per trajectory K.
    pub const STEPS: RangeSpec<usize> = RangeSpec::new(1, 10_000);
    /// Valid numbers of calibration pairs M × K.
    pub const PAIRS: RangeSpec<usize> = RangeSpec::new(1, 1_000_000);

    /// Validate once: counts in their ranges, ordered positive ranges, `keep` in [0, 1).
    pub fn check(self) -> Result<ValidCalibParams> {
        let bad = |name: &'static str, value: String, reason: &str| Error::InvalidParameter {
            name,
            value,
            reason: reason.into(),
        };
        Self::TRAJECTORIES.check("trajectories", self.trajectories)?;
        Self::STEPS.check("steps", self.steps)?;
        Self::PAIRS.check("pairs", self.trajectories * self.steps)?;
        if self.redirect_every == 0 {
            return Err(bad("redirect_every", "0".into(), "must be >= 1"));
        }
        for (name, r) in [
            ("lin_step", self.lin_step),
            ("ang_step", self.ang_step),
            ("shape_scale", self.shape_scale),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1]) {
                return Err(bad(
                    name,
                    format!("{r:?}"),
                    "must be finite with 0 < lo <= hi",
                ));
            }
        }
        if !(self.keep.is_finite() && (0.0..1.0).contains(&self.keep)) {
            return Err(bad("keep", self.keep.to_string(), "must be in [0, 1)"));
        }
        if !(self.max_tilt.is_finite() && self.max_tilt > 0.0) {
            return Err(bad("max_tilt", self.max_tilt.to_string(), "must be > 0"));
        }
        if let Some(b) = self.workspace {
            if !(0..3).all(|i| b.min[i].is_finite() && b.max[i].is_finite() && b.min[i] < b.max[i])
            {
                return Err(bad(
                    "workspace",
                    format!("{b:?}"),
                    "needs min < max on every axis",
                ));
            }
        }
        Ok(ValidCalibParams(self))
    }
}

fn gaussian6<R: Rng + ?Sized>(rng: &mut R) -> Vec6 {
    let mut v = Vec6::zeros();
    for i in 0..6 {
        v[i] = StandardNormal.sample(rng);
    }
    v
}

fn uniform<R: Rng + ?Sized>(rng: &mut R, r: [f64; 2]) -> f64 {
    if r[0] == r[1] {
        r[0]
    } else {
        rng.random_range(r[0]..r[1])
    }
}

/// Draw and discard `n` standard normals. Earlier versions drew the circle's
/// and square's planes (two random rotations, 8 normals) for every pattern
/// at the start of a trajectory; the draws are kept so that a seed gives
/// the same random motion as before.
fn skip_normals<R: Rng + ?Sized>(rng: &mut R, n: usize) {
    for _ in 0..n {
        let _: f64 = StandardNormal.sample(rng);
    }
}

/// Point on a unit closed curve at phase `s ∈ [0, 1]`, in the base's
/// horizontal (x–y) plane, starting at the origin.
fn shape_point(pattern: CalibPattern, s: f64) -> Vector3<f64> {
    match pattern {
        CalibPattern::Circle | CalibPattern::Random => {
            let a = 2.0 * PI * s;
            Vector3::new(a.cos() - 1.0, a.sin(), 0.0)
        }
        CalibPattern::Square => {
            // Unit square starting at the origin, counter-clockwise.
            let t = (s * 4.0).rem_euclid(4.0);
            let (side, f) = (t.floor() as u32, t.fract());
            match side {
                0 => Vector3::new(f, 0.0, 0.0),
                1 => Vector3::new(1.0, f, 0.0),
                2 => Vector3::new(1.0 - f, 1.0, 0.0),
                _ => Vector3::new(0.0, 1.0 - f, 0.0),
            }
        }
    }
}

/// The command generator for one calibration trajectory. Call
/// [`CalibrationMotion::next_command`] once per tick with the current TCP pose.
#[derive(Clone, Debug)]
pub struct CalibrationMotion {
    params: CalibParams,
    workspace: WorkspaceBox,
    start: Pose,
    step: usize,
    direction: Vec6,
    // shape variants: the scale drawn, and the loop's size, m per unit shape
    scale: f64,
    lin_size: f64,
}

impl CalibrationMotion {
    /// A trajectory starting at `start` (TCP in the base frame), drawing its
    /// random choices from `rng`.
    pub fn new<R: Rng + ?Sized>(params: &ValidCalibParams, start: Pose, rng: &mut R) -> Self {
        let p = *params.get();
        let workspace = p
            .workspace
            .unwrap_or_else(|| WorkspaceBox::around(start.position, Vector3::repeat(0.15)));
        let scale = uniform(rng, p.shape_scale);
        let direction = gaussian6(rng);
        skip_normals(rng, 8);
        // Shape size chosen so that a scale-1 loop has the mid random step per tick.
        let mid_lin = 0.5 * (p.lin_step[0] + p.lin_step[1]);
        let perimeter = match p.pattern {
            CalibPattern::Square => 4.0,
            _ => 2.0 * PI,
        };
        let k = p.steps as f64;
        Self {
            params: p,
            workspace,
            start,
            step: 0,
            direction,
            scale,
            lin_size: scale * mid_lin * k / perimeter,
        }
    }

    /// The scale factor this trajectory drew from
    /// [`CalibParams::shape_scale`] (dimensionless; the circle and square
    /// use it, the random motion draws it and ignores it).
    pub fn shape_scale(&self) -> f64 {
        self.scale
    }

    /// The next Cartesian delta command `[lin (m); rotvec (rad)]` (base frame)
    /// for the arm currently at `current` (TCP, base frame).
    pub fn next_command<R: Rng + ?Sized>(&mut self, current: &Pose, rng: &mut R) -> Vec6 {
        let p = &self.params;
        let mut u = match p.pattern {
            CalibPattern::Random => {
                if self.step > 0 && self.step.is_multiple_of(p.redirect_every) {
                    let fresh = gaussian6(rng);
                    let norm = (p.keep * p.keep + (1.0 - p.keep).powi(2)).sqrt();
                    self.direction = (self.direction * p.keep + fresh * (1.0 - p.keep)) / norm;
                }
                let s_lin = uniform(rng, p.lin_step);
                let s_ang = uniform(rng, p.ang_step);
                let d = &self.direction;
                Vec6::new(
                    d[0] * s_lin,
                    d[1] * s_lin,
                    d[2] * s_lin,
                    d[3] * s_ang,
                    d[4] * s_ang,
                    d[5] * s_ang,
                )
            }
            CalibPattern::Circle | CalibPattern::Square => {
                let k = p.steps as f64;
                let s0 = self.step as f64 / k;
                let s1 = (self.step + 1) as f64 / k;
                // In the base's x–y plane; z and the orientation held.
                let dl = (shape_point(p.pattern, s1) - shape_point(p.pattern, s0)) * self.lin_size;
                Vec6::new(dl.x, dl.y, 0.0, 0.0, 0.0, 0.0)
            }
        };
        // Workspace box: mirror components that would leave it.
        for i in 0..3 {
            let next = current.position[i] + u[i];
            if next > self.workspace.max[i] || next < self.workspace.min[i] {
                u[i] = -u[i];
                self.direction[i] = -self.direction[i];
            }
        }
        // Orientation cone around the start: mirror the angular step along the
        // deviation axis when it would increase a deviation beyond max_tilt.
        let dev = self.start.delta_to(current).ang;
        let dev_norm = dev.norm();
        if dev_norm > p.max_tilt {
            let axis = dev / dev_norm;
            let ang = Vector3::new(u[3], u[4], u[5]);
            let along = ang.dot(&axis);
            if along > 0.0 {
                let m = ang - axis * (2.0 * along);
                u[3] = m.x;
                u[4] = m.y;
                u[5] = m.z;
                let d = Vector3::new(self.direction[3], self.direction[4], self.direction[5]);
                let dm = d - axis * (2.0 * d.dot(&axis)).max(0.0);
                self.direction[3] = dm.x;
                self.direction[4] = dm.y;
                self.direction[5] = dm.z;
            }
        }
        self.step += 1;
        u
    }
}

/// The data a calibration run records.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CalibrationData {
    /// Achieved state deltas `p_{t+1} ⊖ p_t`, `[m; rotvec rad]`, base frame.
    pub deltas: Vec<Vec6>,
    /// Executed (post-clip) commands, `[m; rotvec rad]`, base frame.
    pub commands: Vec<Vec6>,
    /// TCP poses per trajectory (K + 1 each), base frame.
    pub trajectories: Vec<Vec<Pose>>,
}

impl CalibrationData {
    /// The `(Δp, u)` pairs.
    pub fn pairs(&self) -> impl Iterator<Item = (&Vec6, &Vec6)> {
        self.deltas.iter().zip(self.commands.iter())
    }

    /// Accumulate into a least-squares fit.
    pub fn least_squares(&self) -> LeastSquares {
        let mut ls = LeastSquares::new();
        for (d, u) in self.pairs() {
            ls.push(d, u);
        }
        ls
    }
}

/// Run the calibration motion on `arm`: `M` trajectories of `K` ticks, calling
/// `reset(arm, m)` before trajectory `m` (move to a home pose, re-seed a
/// simulator, ...). Records the achieved deltas and the executed commands.
/// The gripper target is held at `gripper_target` throughout.
pub fn run_calibration<A, R, F>(
    arm: &mut A,
    params: &ValidCalibParams,
    gripper_target: f64,
    rng: &mut R,
    mut reset: F,
) -> Result<CalibrationData>
where
    A: Arm,
    R: Rng + ?Sized,
    F: FnMut(&mut A, usize) -> Result<()>,
{
    let p = params.get();
    let mut data = CalibrationData {
        deltas: Vec::with_capacity(p.trajectories * p.steps),
        commands: Vec::with_capacity(p.trajectories * p.steps),
        trajectories: Vec::with_capacity(p.trajectories),
    };
    for m in 0..p.trajectories {
        reset(arm, m)?;
        let start = arm.tcp_to_base();
        let mut motion = CalibrationMotion::new(params, start, rng);
        let mut poses = Vec::with_capacity(p.steps + 1);
        poses.push(start);
        let mut current = start;
        for _ in 0..p.steps {
            let u = motion.next_command(&current, rng);
            let tick = arm.step(&u, gripper_target)?;
            data.deltas
                .push(current.delta_to(&tick.tcp_to_base).to_rotvec6());
            data.commands.push(tick.executed);
            current = tick.tcp_to_base;
            poses.push(current);
        }
        data.trajectories.push(poses);
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn pattern_names_round_trip() {
        assert_eq!(CalibPattern::ALL.len(), CalibPattern::NAMES.len());
        for (p, name) in CalibPattern::ALL.into_iter().zip(CalibPattern::NAMES) {
            assert_eq!(p.to_string(), *name);
            assert_eq!(name.parse::<CalibPattern>().unwrap(), p);
            // The serde name is the same.
            assert_eq!(serde_json::to_value(p).unwrap(), *name);
        }
        let e = "zig".parse::<CalibPattern>().unwrap_err().to_string();
        assert!(
            e.contains("zig") && e.contains("random, circle, square"),
            "{e}"
        );
    }

    #[test]
    fn counts_have_ranges() {
        let with = |trajectories, steps| CalibParams {
            trajectories,
            steps,
            ..Default::default()
        };
        assert!(with(1, 1).check().is_ok());
        assert!(with(1000, 1000).check().is_ok());
        assert!(with(100, 10_000).check().is_ok());
        for (m, k, field, range) in [
            (0, 50, "trajectories", "[1, 1000]"),
            (1001, 50, "trajectories", "[1, 1000]"),
            (usize::MAX, usize::MAX, "trajectories", "[1, 1000]"),
            (10, 0, "steps", "[1, 10000]"),
            (10, 10_001, "steps", "[1, 10000]"),
            (1000, 10_000, "pairs", "[1, 1000000]"),
        ] {
            match with(m, k).check() {
                Err(Error::OutOfRange { name, range: r, .. }) => {
                    assert_eq!((name, r.as_str()), (field, range), "{m} x {k}");
                }
                other => panic!("{m} x {k}: {other:?}"),
            }
        }
        // The validated type serialises as the parameters and checks on the way in.
        let v = with(12, 34).check().unwrap();
        let json = serde_json::to_string(&v).unwrap();
        assert_eq!(json, serde_json::to_string(&with(12, 34)).unwrap());
        assert_eq!(serde_json::from_str::<ValidCalibParams>(&json).unwrap(), v);
        let bad = serde_json::to_string(&with(0, 34)).unwrap();
        assert!(serde_json::from_str::<ValidCalibParams>(&bad).is_err());
        assert_eq!(ValidCalibParams::default().get(), &CalibParams::default());
    }

    fn start() -> Pose {
        Pose::new(
            Vector3::new(0.5, 0.0, 0.3),
            UnitQuaternion::from_euler_angles(3.0, 0.0, 0.0),
        )
    }

    /// Run a pattern open-loop on a perfect arm (pose += command).
    fn run(pattern: CalibPattern, seed: u64) -> Vec<Vec6> {
        let params = CalibParams {
            pattern,
            ..Default::default()
        }
        .check()
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for _ in 0..params.get().trajectories {
            let mut pose = start();
            let mut m = CalibrationMotion::new(&params, pose, &mut rng);
            for _ in 0..params.get().steps {
                let u = m.next_command(&pose, &mut rng);
                pose = pose.apply_delta(&crate::CartesianDelta::new(
                    u.fixed_rows::<3>(0).into(),
                    u.fixed_rows::<3>(3).into(),
                ));
                out.push(u);
            }
        }
        out
    }

    #[test]
    fn same_seed_same_bits() {
        for pattern in [
            CalibPattern::Random,
            CalibPattern::Circle,
            CalibPattern::Square,
        ] {
            let a = run(pattern, 42);
            let b = run(pattern, 42);
            let bits = |v: &[Vec6]| {
                v.iter()
                    .flat_map(|u| u.iter().map(|x| x.to_bits()))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&a), bits(&b));
            assert_ne!(bits(&a), bits(&run(pattern, 43)));
            assert_eq!(a.len(), 500);
        }
    }

    #[test]
    fn random_step_sizes_match_the_recipe() {
        let u = run(CalibPattern::Random, 1);
        // |u_lin| = s·|ε_lin| with s ∈ [0.002, 0.01] and ε_lin ~ N(0, I3): mean
        // |ε_lin| ≈ 1.596, so the mean |u_lin| ≈ 0.006 · 1.596 ≈ 0.0096 m.
        let mean_lin: f64 =
            u.iter().map(|v| v.fixed_rows::<3>(0).norm()).sum::<f64>() / u.len() as f64;
        let mean_ang: f64 =
            u.iter().map(|v| v.fixed_rows::<3>(3).norm()).sum::<f64>() / u.len() as f64;
        assert!((0.006..0.014).contains(&mean_lin), "{mean_lin}");
        assert!((0.012..0.036).contains(&mean_ang), "{mean_ang}");
        // Every direction is excited: the fit on a perfect arm recovers W = I.
        let mut ls = LeastSquares::new();
        for v in &u {
            ls.push(v, v);
        }
        let fit = ls.fit(0.0).unwrap();
        assert!((fit.w - crate::Mat6::identity()).abs().max() < 1e-9);
    }

    #[test]
    fn direction_persists_between_redirects() {
        let params = CalibParams::default().check().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pose = start();
        let mut m = CalibrationMotion::new(&params, pose, &mut rng);
        // Without the workspace acting (pose held at the start), steps 0..9
        // share one direction: linear parts are parallel.
        let cmds: Vec<Vec6> = (0..20).map(|_| m.next_command(&pose, &mut rng)).collect();
        let dir = |v: &Vec6| v.fixed_rows::<3>(0).normalize();
        for c in &cmds[1..10] {
            assert!((dir(c) - dir(&cmds[0])).norm() < 1e-12);
        }
        assert!((dir(&cmds[10]) - dir(&cmds[0])).norm() > 1e-6);
    }

    #[test]
    fn stays_in_workspace_and_tilt_cone() {
        let params = CalibParams {
            trajectories: 1,
            steps: 2000,
            ..Default::default()
        }
        .check()
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let s = start();
        let mut pose = s;
        let mut m = CalibrationMotion::new(&params, pose, &mut rng);
        let ws = WorkspaceBox::around(s.position, Vector3::repeat(0.15));
        for _ in 0..2000 {
            let u = m.next_command(&pose, &mut rng);
            pose = pose.apply_delta(&crate::CartesianDelta::new(
                u.fixed_rows::<3>(0).into(),
                u.fixed_rows::<3>(3).into(),
            ));
            assert!(ws.contains(&pose.position), "{}", pose.position);
            // max_tilt plus at most one step past it
            assert!(s.delta_to(&pose).ang.norm() < 0.6 + 0.1);
        }
    }

    #[test]
    fn shapes_close_and_scale() {
        let params_for = |pattern| {
            CalibParams {
                pattern,
                ..Default::default()
            }
            .check()
            .unwrap()
        };
        for pattern in [CalibPattern::Circle, CalibPattern::Square] {
            let params = params_for(pattern);
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let mut perimeters = Vec::new();
            for _ in 0..200 {
                // Pose held at the start: neither the box nor the cone acts.
                let pose = start();
                let mut m = CalibrationMotion::new(&params, pose, &mut rng);
                let traj: Vec<Vec6> = (0..50).map(|_| m.next_command(&pose, &mut rng)).collect();
                let sum: Vec6 = traj.iter().sum();
                assert!(sum.norm() < 1e-12, "{pattern:?} loop does not close: {sum}");
                let perim: f64 = traj.iter().map(|v| v.fixed_rows::<3>(0).norm()).sum();
                perimeters.push(perim);
                if pattern == CalibPattern::Circle {
                    // constant chord per step
                    let c0 = traj[0].fixed_rows::<3>(0).norm();
                    assert!(traj
                        .iter()
                        .all(|v| (v.fixed_rows::<3>(0).norm() - c0).abs() < 1e-12));
                }
            }
            // Scale-1 perimeter is 50 steps × 6 mm = 0.3 m (the circle's chords
            // are a hair shorter); scales span U[0.2, 4.0].
            let lo = perimeters.iter().cloned().fold(f64::MAX, f64::min);
            let hi = perimeters.iter().cloned().fold(0.0, f64::max);
            assert!((0.2 * 0.3 * 0.99..0.3).contains(&lo), "{lo}");
            assert!(hi <= 4.0 * 0.3 + 1e-9 && hi > 3.0 * 0.3, "{hi}");
        }
    }

    #[test]
    fn shapes_lie_in_the_base_horizontal_plane_at_scales_covering_the_range() {
        for pattern in [CalibPattern::Circle, CalibPattern::Square] {
            let params = CalibParams {
                pattern,
                ..Default::default()
            }
            .check()
            .unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(6);
            let mut scales = Vec::new();
            for _ in 0..200 {
                // A perfect arm (pose += command): every sample of the
                // trajectory at the start's height and orientation.
                let s = start();
                let mut pose = s;
                let mut m = CalibrationMotion::new(&params, pose, &mut rng);
                scales.push(m.shape_scale());
                for _ in 0..params.get().steps {
                    let u = m.next_command(&pose, &mut rng);
                    assert_eq!(u.fixed_rows::<4>(2).norm(), 0.0, "{pattern:?}: {u}");
                    pose = pose.apply_delta(&crate::CartesianDelta::new(
                        u.fixed_rows::<3>(0).into(),
                        u.fixed_rows::<3>(3).into(),
                    ));
                    assert!(
                        (pose.position.z - s.position.z).abs() < 1e-12,
                        "{pattern:?}: z {} vs {}",
                        pose.position.z,
                        s.position.z
                    );
                    let q = (pose.rotation.coords - s.rotation.coords).abs().max();
                    assert!(q < 1e-12, "{pattern:?}: the orientation moved by {q}");
                }
            }
            // The scales are U[0.2, 4.0]: inside it, and 200 draws reach
            // within 0.1 of either end (a miss has probability < 1e-2).
            let lo = scales.iter().cloned().fold(f64::MAX, f64::min);
            let hi = scales.iter().cloned().fold(0.0, f64::max);
            assert!((0.2..0.3).contains(&lo), "{pattern:?}: lowest scale {lo}");
            assert!(hi > 3.9 && hi <= 4.0, "{pattern:?}: highest scale {hi}");
        }
    }

    #[test]
    fn check_refuses_bad_params() {
        let bad = [
            CalibParams {
                trajectories: 0,
                ..Default::default()
            },
            CalibParams {
                lin_step: [0.01, 0.002],
                ..Default::default()
            },
            CalibParams {
                keep: 1.0,
                ..Default::default()
            },
            CalibParams {
                ang_step: [f64::NAN, 0.1],
                ..Default::default()
            },
        ];
        for p in bad {
            assert!(p.check().is_err(), "{p:?}");
        }
    }
}
