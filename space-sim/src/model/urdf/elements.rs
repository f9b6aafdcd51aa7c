//! Checks and conversions of single URDF elements: `<origin>` (finite, a plausible
//! offset), `<axis>` (a finite non-zero vector), `<limit>` (present where needed, ordered,
//! plausible), `<inertial>` (mass and a physical inertia tensor) and `<collision>`
//! (positive shape sizes, meshes resolved). Lengths in m, angles in rad, masses in kg.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, SymmetricEigen, Translation3, Unit, UnitQuaternion, Vector3};

use super::{
    Loader, MAX_EFFORT, MAX_INERTIA, MAX_MASS, MAX_OFFSET, MAX_PRISMATIC_RANGE,
    MAX_PRISMATIC_VELOCITY, MAX_ROTATIONAL_RANGE, MAX_ROTATIONAL_VELOCITY, TRIANGLE_TOLERANCE,
};
use crate::error::{Error, Result};
use crate::model::{Collision, CollisionShape, Inertial, JointKind, JointLimits};

impl Loader<'_> {
    /// An `<origin>` as an isometry: finite, the offset within ±[`MAX_OFFSET`].
    pub(super) fn origin(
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

    pub(super) fn axis(&self, j: &urdf_rs::Joint) -> Result<Unit<Vector3<f64>>> {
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

    pub(super) fn limits(&mut self, j: &urdf_rs::Joint, kind: JointKind) -> Result<JointLimits> {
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

    pub(super) fn inertial(&mut self, link: &urdf_rs::Link) -> Result<Option<Inertial>> {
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

    pub(super) fn collisions(&mut self, link: &urdf_rs::Link) -> Result<Vec<Collision>> {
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
