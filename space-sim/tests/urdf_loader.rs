//! The URDF loader: malformed files are rejected with an error naming the
//! file, the element and what is wrong; vendor-style files load with
//! warnings.

use std::path::{Path, PathBuf};

use space_sim::model::{
    Attachment, ChainSpec, CollisionShape, GripperInertia, LoadOptions, RobotModel,
};
use space_sim::Error;

use space_testkit::urdf::{two_joint_arm as arm, GOOD_LIMIT};

fn spec() -> ChainSpec {
    ChainSpec::new("base", "l2", "tcp")
}

/// Writes `text` to a temp file and loads it; returns the error and the path.
fn load_err(text: &str) -> (Error, PathBuf, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("robot.urdf");
    std::fs::write(&path, text).unwrap();
    let err = RobotModel::from_urdf_file(&path, &spec()).expect_err("should be rejected");
    (err, path, dir)
}

/// The error's message names the file and contains every `needle`.
fn assert_message(err: &Error, path: &Path, needles: &[&str]) {
    let msg = err.to_string();
    println!("{msg}");
    assert!(
        msg.contains(&path.display().to_string()),
        "no path in: {msg}"
    );
    for n in needles {
        assert!(msg.contains(n), "`{n}` not in: {msg}");
    }
}

#[test]
fn the_template_loads() {
    let model = RobotModel::from_urdf_str(&arm(&[]), "<test>", &spec()).unwrap();
    assert_eq!(model.dof(), 2);
    assert!(model.warnings.is_empty(), "{:?}", model.warnings);
    let n = model.nominal::<2>(GripperInertia::Included).unwrap();
    assert!((n.total_mass() - 1.5).abs() < 1e-12);
}

#[test]
fn missing_file() {
    let err = RobotModel::from_urdf_file("/nonexistent/robot.urdf", &spec()).unwrap_err();
    assert!(matches!(err, Error::Io { .. }));
    assert_message(&err, Path::new("/nonexistent/robot.urdf"), &["cannot read"]);
}

#[test]
fn malformed_xml() {
    let text = arm(&[("<link name=\"tcp\"/>", "<link name=\"tcp\">")]);
    let (err, path, _d) = load_err(&text);
    assert!(matches!(err, Error::MalformedUrdf { .. }), "{err:?}");
    assert_message(&err, &path, &["line", "XML"]);

    let (err, path, _d) = load_err("<robot name=\"x\"><link name=\"a\"></robot>");
    assert!(matches!(err, Error::MalformedUrdf { .. }), "{err:?}");
    assert_message(&err, &path, &["line 1:"]);

    let (err, path, _d) = load_err("");
    assert!(matches!(err, Error::MalformedUrdf { .. }), "{err:?}");
    assert_message(&err, &path, &["<robot>"]);

    let (err, path, _d) = load_err("<sdf><model/></sdf>");
    assert_message(&err, &path, &["root element must be <robot>"]);
}

#[test]
fn missing_attribute_and_bad_numbers_name_the_element() {
    let text = arm(&[(
        "<parent link=\"l1\"/><child link=\"l2\"/>",
        "<child link=\"l2\"/>",
    )]);
    let (err, path, _d) = load_err(&text);
    assert!(matches!(err, Error::MalformedUrdf { .. }), "{err:?}");
    assert_message(&err, &path, &["joint `j2`", "missing <parent"]);

    let (err, path, _d) = load_err(&arm(&[("L2MASS", "heavy")]));
    assert_message(&err, &path, &["link `l2` <mass>", "value", "heavy"]);

    let (err, path, _d) = load_err(&arm(&[("<axis xyz=\"0 1 0\"/>", "<axis xyz=\"0 1\"/>")]));
    assert_message(&err, &path, &["joint `j2` <axis>", "3 numbers"]);

    let limit = r#"<limit lower="-2" upper="2" effort="50"/>"#;
    let (err, path, _d) = load_err(&arm(&[("J2LIMIT", limit)]));
    assert_message(&err, &path, &["joint `j2` <limit>", "velocity"]);
}

#[test]
fn missing_link() {
    let (err, path, _d) = load_err(&arm(&[(
        "<parent link=\"l1\"/><child link=\"l2\"/>",
        "<parent link=\"l9\"/><child link=\"l2\"/>",
    )]));
    assert!(matches!(err, Error::MissingLink { .. }), "{err:?}");
    assert_message(&err, &path, &["joint `j2` <parent>", "`l9`"]);

    // A chain link that is not in the file.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("robot.urdf");
    std::fs::write(&p, arm(&[])).unwrap();
    let err =
        RobotModel::from_urdf_file(&p, &ChainSpec::new("base", "l2", "gripper_tcp")).unwrap_err();
    assert!(matches!(err, Error::MissingLink { .. }), "{err:?}");
    assert_message(&err, &p, &["TCP", "`gripper_tcp`"]);
}

#[test]
fn missing_mimic_joint() {
    let limit = format!("{GOOD_LIMIT}<mimic joint=\"j7\" multiplier=\"1\"/>");
    let extra = format!(
        r#"<link name="f"><inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>
        <joint name="finger" type="prismatic"><parent link="l2"/><child link="f"/><axis xyz="0 1 0"/>{limit}</joint>"#
    );
    let (err, path, _d) = load_err(&arm(&[("EXTRA", &extra)]));
    assert!(matches!(err, Error::MissingJoint { .. }), "{err:?}");
    assert_message(&err, &path, &["joint `finger` <mimic>", "`j7`"]);
}

#[test]
fn cycles_and_trees() {
    // l2 → l1 closes a loop with j1/j2.
    let extra =
        r#"<joint name="back" type="fixed"><parent link="l2"/><child link="base"/></joint>"#;
    let (err, path, _d) = load_err(&arm(&[("EXTRA", extra)]));
    assert!(matches!(err, Error::Topology { .. }), "{err:?}");
    assert_message(&err, &path, &["cycle"]);

    // Two parents.
    let extra =
        r#"<joint name="again" type="fixed"><parent link="base"/><child link="l2"/></joint>"#;
    let (err, path, _d) = load_err(&arm(&[("EXTRA", extra)]));
    assert!(matches!(err, Error::Topology { .. }), "{err:?}");
    assert_message(&err, &path, &["link `l2`", "two parent joints"]);

    // Two roots.
    let (err, path, _d) = load_err(&arm(&[("EXTRA", r#"<link name="stray"/>"#)]));
    assert_message(&err, &path, &["2 root links", "stray"]);

    // A TCP that is not below the base.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("robot.urdf");
    std::fs::write(&p, arm(&[])).unwrap();
    let err = RobotModel::from_urdf_file(&p, &ChainSpec::new("l1", "l1", "base")).unwrap_err();
    assert!(matches!(err, Error::Topology { .. }), "{err:?}");
    assert_message(&err, &p, &["not below the chain base"]);

    // An arm joint after the flange.
    let err = RobotModel::from_urdf_file(&p, &ChainSpec::new("base", "l1", "tcp")).unwrap_err();
    assert_message(
        &err,
        &p,
        &["joint `j2`", "flange must come after the last arm joint"],
    );

    // Duplicate names.
    let (err, path, _d) = load_err(&arm(&[("EXTRA", r#"<link name="l1"/>"#)]));
    assert!(
        matches!(err, Error::DuplicateName { kind: "link", .. }),
        "{err:?}"
    );
    assert_message(&err, &path, &["duplicate link name `l1`"]);
}

#[test]
fn bad_masses() {
    let (err, path, _d) = load_err(&arm(&[("L2MASS", "0")]));
    assert!(matches!(err, Error::InvalidMass { .. }), "{err:?}");
    assert_message(
        &err,
        &path,
        &["link `l2`", "moved by joint `j2`", "no mass"],
    );

    let (err, path, _d) = load_err(&arm(&[("L2MASS", "-1.5")]));
    assert!(matches!(err, Error::InvalidMass { .. }), "{err:?}");
    assert_message(
        &err,
        &path,
        &["link `l2` <inertial><mass>", "-1.5", "negative"],
    );

    // A massless moving link is fine when a fixed child carries mass.
    let text = arm(&[
        ("L2MASS", "0"),
        ("L2IXX", "0"),
        (
            "<link name=\"tcp\"/>",
            r#"<link name="tcp"><inertial><mass value="0.3"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>"#,
        ),
    ]);
    let model = RobotModel::from_urdf_str(&text, "<test>", &spec()).unwrap();
    assert!(
        (model
            .body_inertial(2, GripperInertia::Included)
            .unwrap()
            .mass
            - 0.3)
            .abs()
            < 1e-12
    );
}

#[test]
fn bad_inertias() {
    // Not positive definite.
    let (err, path, _d) = load_err(&arm(&[("L2IXX", "-0.01")]));
    assert!(matches!(err, Error::InvalidInertia { .. }), "{err:?}");
    assert_message(
        &err,
        &path,
        &["link `l2` <inertial><inertia>", "not positive definite"],
    );

    // Positive definite but no rigid body: 0.1 > 0.01 + 0.005.
    let (err, path, _d) = load_err(&arm(&[("L2IXX", "0.1")]));
    assert!(matches!(err, Error::InvalidInertia { .. }), "{err:?}");
    assert_message(&err, &path, &["link `l2`", "triangle inequality"]);
}

#[test]
fn unknown_and_unsupported_joint_types() {
    let (err, path, _d) = load_err(&arm(&[("J2TYPE", "hinge")]));
    assert!(matches!(err, Error::UnsupportedJointType { .. }), "{err:?}");
    assert_message(
        &err,
        &path,
        &["joint `j2`", "`hinge`", "not a URDF joint type"],
    );

    let (err, path, _d) = load_err(&arm(&[("J2TYPE", "floating")]));
    assert!(matches!(err, Error::UnsupportedJointType { .. }), "{err:?}");
    assert_message(&err, &path, &["joint `j2`", "`floating`"]);
}

#[test]
fn non_finite_or_absurd_joint_dynamics() {
    for dynamics in [
        r#"<dynamics damping="nan"/>"#,
        r#"<dynamics damping="-1"/>"#,
        r#"<dynamics friction="inf"/>"#,
        r#"<dynamics damping="0.1" friction="1e9"/>"#,
    ] {
        let joint = format!("{GOOD_LIMIT}{dynamics}");
        let (err, path, _d) = load_err(&arm(&[("J2LIMIT", joint.as_str())]));
        assert!(
            matches!(err, Error::MalformedUrdf { .. }),
            "{dynamics}: {err:?}"
        );
        assert_message(&err, &path, &["joint `j2` <dynamics>", "must be finite"]);
    }
    // Plausible values load.
    let joint = format!(r#"{GOOD_LIMIT}<dynamics damping="0.5" friction="0.2"/>"#);
    let text = arm(&[("J2LIMIT", joint.as_str())]);
    RobotModel::from_urdf_str(&text, "<test>", &spec()).unwrap();
}

#[test]
fn absurd_limits() {
    let cases = [
        (
            r#"<limit lower="1" upper="-1" effort="50" velocity="2"/>"#,
            "not below upper",
        ),
        (
            r#"<limit lower="-2" upper="2" effort="50" velocity="0"/>"#,
            "velocity limit 0",
        ),
        (
            r#"<limit lower="-2" upper="2" effort="-3" velocity="2"/>"#,
            "effort limit -3 must be positive",
        ),
        (
            r#"<limit lower="-50" upper="50" effort="50" velocity="2"/>"#,
            "absurd",
        ),
        (
            r#"<limit lower="-2" upper="2" effort="50" velocity="5000"/>"#,
            "absurd",
        ),
        (
            r#"<limit lower="-2" upper="2" effort="1e9" velocity="2"/>"#,
            "absurd",
        ),
        (
            r#"<limit lower="nan" upper="2" effort="50" velocity="2"/>"#,
            "finite",
        ),
        ("", "missing"),
    ];
    for (limit, needle) in cases {
        let (err, path, _d) = load_err(&arm(&[("J2LIMIT", limit)]));
        assert!(
            matches!(err, Error::InvalidLimit { .. }),
            "{limit}: {err:?}"
        );
        assert_message(&err, &path, &["joint `j2` <limit>", needle]);
    }
}

#[test]
fn mimic_in_the_arm_chain_is_unsupported() {
    let limit = format!("{GOOD_LIMIT}<mimic joint=\"j1\"/>");
    let (err, path, _d) = load_err(&arm(&[("J2LIMIT", &limit)]));
    assert!(matches!(err, Error::Unsupported { .. }), "{err:?}");
    assert_message(&err, &path, &["joint `j2` <mimic>"]);
}

/// A vendor-style file as `xacro` expands it: namespaces, comments,
/// `<transmission>`/`<gazebo>` blocks, `package://` meshes for visuals and
/// collisions, a `world` root above the arm's base, fixed frames (`base`,
/// `flange`, `tool0`), a continuous joint without `<limit>`, a four-joint
/// mimic finger linkage without inertials, and an inertia on a massless link.
const VENDOR: &str = r#"<?xml version="1.0" ?>
<!-- =================================================================================== -->
<!-- |    This document was autogenerated by xacro from vendor_arm.urdf.xacro            | -->
<!-- =================================================================================== -->
<robot name="vendor_arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <link name="world"/>
  <joint name="world_joint" type="fixed">
    <parent link="world"/><child link="base_link"/>
    <origin rpy="0 0 0" xyz="0 0 0.8"/>
  </joint>
  <link name="base_link">
    <visual><geometry><mesh filename="package://vendor_description/meshes/visual/base.dae"/></geometry>
      <material name="LightGrey"><color rgba="0.7 0.7 0.7 1.0"/></material></visual>
    <collision><geometry><mesh filename="package://vendor_description/meshes/collision/base.stl"/></geometry></collision>
    <inertial><mass value="0.0"/><origin rpy="0 0 0" xyz="0 0 0"/>
      <inertia ixx="0.0044" ixy="0" ixz="0" iyy="0.0044" iyz="0" izz="0.0072"/></inertial>
  </link>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <origin rpy="0 0 3.141592653589793" xyz="0 0 0"/>
    <parent link="base_link"/><child link="base"/>
  </joint>
  <link name="base"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin rpy="0 0 0" xyz="0 0 0.089159"/><axis xyz="0 0 1"/>
    <limit effort="150.0" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
    <safety_controller k_position="20" k_velocity="0.0" soft_lower_limit="-6.1" soft_upper_limit="6.1"/>
  </joint>
  <link name="shoulder_link">
    <collision><geometry><mesh filename="package://vendor_description/meshes/collision/shoulder.stl" scale="0.001 0.001 0.001"/></geometry></collision>
    <inertial><mass value="3.7"/><origin rpy="0 0 0" xyz="0 0 0"/>
      <inertia ixx="0.0102675" ixy="0" ixz="0" iyy="0.0102675" iyz="0" izz="0.00666"/></inertial>
  </link>
  <joint name="wrist_joint" type="continuous">
    <parent link="shoulder_link"/><child link="wrist_link"/>
    <origin rpy="0 1.570796325 0" xyz="0 0.13585 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="wrist_link">
    <collision><origin xyz="0 0 0.05"/><geometry><mesh filename="meshes/wrist.stl"/></geometry></collision>
    <inertial><mass value="1.2"/><origin rpy="0 0 0" xyz="0 0 0.05"/>
      <inertia ixx="0.0026" ixy="0" ixz="0" iyy="0.0026" iyz="0" izz="0.0022"/></inertial>
  </link>
  <joint name="ee_fixed_joint" type="fixed">
    <parent link="wrist_link"/><child link="flange"/><origin rpy="0 0 1.5707963" xyz="0 0.0823 0"/>
  </joint>
  <link name="flange"/>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/><child link="tool0"/><origin rpy="1.5707963 0 1.5707963" xyz="0 0 0"/>
  </joint>
  <link name="tool0"/>
  <joint name="gripper_mount" type="fixed">
    <parent link="tool0"/><child link="gripper_base"/>
  </joint>
  <link name="gripper_base">
    <visual><geometry><mesh filename="package://gripper_description/meshes/visual/base.dae"/></geometry></visual>
    <inertial><mass value="0.636"/><origin xyz="0 0 0.04"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0005"/></inertial>
  </link>
  <joint name="finger_joint" type="revolute">
    <parent link="gripper_base"/><child link="left_outer_knuckle"/>
    <origin rpy="0 0 3.141592653589793" xyz="0 -0.0306 0.0549"/><axis xyz="1 0 0"/>
    <limit effort="1000" lower="0" upper="0.8" velocity="2.0"/>
  </joint>
  <link name="left_outer_knuckle">
    <collision><geometry><mesh filename="package://gripper_description/meshes/collision/outer_knuckle.stl"/></geometry></collision>
  </link>
  <joint name="left_inner_finger_joint" type="revolute">
    <parent link="left_outer_knuckle"/><child link="left_inner_finger"/>
    <origin rpy="0 0 0" xyz="0 0.0376 0.043"/><axis xyz="1 0 0"/>
    <limit effort="1000" lower="-0.8757" upper="0.8757" velocity="2.0"/>
    <mimic joint="finger_joint" multiplier="-1" offset="0"/>
  </joint>
  <link name="left_inner_finger"/>
  <joint name="right_outer_knuckle_joint" type="revolute">
    <parent link="gripper_base"/><child link="right_outer_knuckle"/>
    <origin rpy="0 0 0" xyz="0 0.0306 0.0549"/><axis xyz="1 0 0"/>
    <limit effort="1000" lower="-0.8" upper="0.8" velocity="2.0"/>
    <mimic joint="finger_joint" multiplier="1"/>
  </joint>
  <link name="right_outer_knuckle"/>
  <joint name="tcp_joint" type="fixed">
    <parent link="gripper_base"/><child link="gripper_tcp"/><origin xyz="0 0 0.15"/>
  </joint>
  <link name="gripper_tcp"/>
  <transmission name="shoulder_pan_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pan_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_pan_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <gazebo reference="shoulder_link"><selfCollide>true</selfCollide></gazebo>
  <gazebo><plugin filename="libgazebo_ros_control.so" name="ros_control"/></gazebo>
</robot>
"#;

#[test]
fn vendor_style_urdf_loads_with_warnings() {
    let dir = tempfile::tempdir().unwrap();
    // A package laid out as on disk, with one of the meshes present.
    let pkg = dir.path().join("vendor_description");
    std::fs::create_dir_all(pkg.join("urdf")).unwrap();
    std::fs::create_dir_all(pkg.join("meshes/collision")).unwrap();
    std::fs::write(
        pkg.join("meshes/collision/shoulder.stl"),
        b"solid x\nendsolid x\n",
    )
    .unwrap();
    let path = pkg.join("urdf/vendor_arm.urdf");
    std::fs::write(&path, VENDOR).unwrap();

    let spec = ChainSpec::new("base_link", "tool0", "gripper_tcp");
    let model = RobotModel::from_urdf_file(&path, &spec).unwrap();
    for w in &model.warnings {
        println!("warning: {w}");
    }
    assert_eq!(model.name, "vendor_arm");
    assert_eq!(model.dof(), 2);
    assert_eq!(model.joints[1].name, "wrist_joint");
    assert!(model.joints[1].limits.upper.is_infinite());
    assert!(model.joints[1].limits.velocity.is_infinite());
    // The gripper's three joints are off the chain; mimics kept.
    assert_eq!(model.gripper_joints.len(), 3);
    assert!(model.gripper_joints.iter().all(|g| g.gripper));
    let index = |name: &str| {
        model
            .gripper_joints
            .iter()
            .position(|g| g.name == name)
            .unwrap()
    };
    let inner = &model.gripper_joints[index("left_inner_finger_joint")];
    assert_eq!(inner.parent, Attachment::Gripper(index("finger_joint")));
    assert!(index("finger_joint") < index("left_inner_finger_joint"));
    assert_eq!(inner.mimic.as_ref().unwrap().multiplier, -1.0);
    // world is above the base and not modelled; base, flange, tool0 are frames.
    assert!(model.link("world").is_none());
    assert!(model.frame("base").is_some() && model.frame("flange").is_some());
    // The shoulder mesh is found through the package folder; the others are not.
    let shoulder = &model.link("shoulder_link").unwrap().collisions[0];
    match &shoulder.shape {
        CollisionShape::Mesh { path, scale, .. } => {
            assert!(path
                .as_ref()
                .unwrap()
                .ends_with("meshes/collision/shoulder.stl"));
            assert_eq!(scale.x, 0.001);
        }
        other => panic!("{other:?}"),
    }
    let missing = |needle: &str| model.warnings.iter().any(|w| w.contains(needle));
    assert!(missing("base.stl") && missing("meshes/wrist.stl") && missing("outer_knuckle.stl"));
    assert!(missing("zero mass"), "ignored base_link inertia");
    assert!(missing("wrist_joint") && missing("left_inner_finger_joint"));
    // The nominal model carries the gripper body (the knuckles are massless).
    let with = model.nominal::<2>(GripperInertia::Included).unwrap();
    let without = model.nominal::<2>(GripperInertia::Excluded).unwrap();
    assert!((with.total_mass() - without.total_mass() - 0.636).abs() < 1e-12);
    let q = nalgebra::SVector::<f64, 2>::new(0.3, -0.4);
    assert!(with.tcp_pose(&q).is_finite());

    // With an explicit package directory the gripper package resolves too.
    let gdir = dir.path().join("elsewhere/gripper_description");
    std::fs::create_dir_all(gdir.join("meshes/collision")).unwrap();
    std::fs::write(
        gdir.join("meshes/collision/outer_knuckle.stl"),
        b"solid x\nendsolid x\n",
    )
    .unwrap();
    let options = LoadOptions {
        package_dirs: vec![("gripper_description".into(), gdir)],
    };
    let model = RobotModel::from_urdf_file_with(&path, &spec, &options).unwrap();
    assert!(!model
        .warnings
        .iter()
        .any(|w| w.contains("outer_knuckle.stl")));
}
