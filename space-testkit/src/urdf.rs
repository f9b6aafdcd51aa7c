//! The two-joint test arm: the template of the URDF loader's malformed-file
//! tests (`space-sim/tests/urdf_loader.rs`) and, filled in with a collision
//! box, a rotated joint, a prismatic joint and a mimic finger, the
//! `urdf_loader` fuzzer's `arm.urdf` seed (`fuzz/examples/make_seeds.rs`).

/// A two-joint arm: `base` → j1 → `l1` → j2 → `l2` → fixed → `tcp`, with the
/// placeholders `L2MASS`, `L2IXX`, `J2TYPE`, `J2LIMIT` and `EXTRA` (spliced in
/// at the end of `<robot>`) that [`two_joint_arm`] fills.
pub const TWO_JOINT_ARM: &str = r#"<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0 0 0.1"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0 0 0.1"/><mass value="L2MASS"/>
      <inertia ixx="L2IXX" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial>
  </link>
  <link name="tcp"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="2"/>
  </joint>
  <joint name="j2" type="J2TYPE">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    J2LIMIT
  </joint>
  <joint name="tcp_joint" type="fixed">
    <parent link="l2"/><child link="tcp"/><origin xyz="0 0 0.2"/>
  </joint>
  EXTRA
</robot>
"#;

/// The `<limit>` of a well-formed revolute j2 (the default `J2LIMIT`).
pub const GOOD_LIMIT: &str = r#"<limit lower="-2" upper="2" effort="50" velocity="2"/>"#;

/// [`TWO_JOINT_ARM`] with `replacements` (pattern, text) applied in order,
/// then the placeholders left filled with a valid arm's values: `l2` of
/// 0.5 kg, a revolute j2 with [`GOOD_LIMIT`], nothing extra.
pub fn two_joint_arm(replacements: &[(&str, &str)]) -> String {
    let mut s = TWO_JOINT_ARM.to_string();
    for (k, v) in replacements {
        s = s.replace(k, v);
    }
    for (k, v) in [
        ("L2MASS", "0.5"),
        ("L2IXX", "0.01"),
        ("J2TYPE", "revolute"),
        ("J2LIMIT", GOOD_LIMIT),
        ("EXTRA", ""),
    ] {
        s = s.replace(k, v);
    }
    s
}

/// The `urdf_loader` fuzzer's `arm.urdf` seed: the two-joint arm with a
/// collision box on `l2`, j1 rotated about z, a prismatic j2 and a finger
/// that mimics j2.
pub fn fuzz_seed_arm() -> String {
    two_joint_arm(&[
        (
            "\n  </link>\n  <link name=\"tcp\"/>",
            r#"
    <collision><geometry><box size="0.1 0.1 0.2"/></geometry></collision>
  </link>
  <link name="tcp"/>
  <link name="finger">
    <inertial><mass value="0.1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>"#,
        ),
        (
            r#"<origin xyz="0 0 0.3"/>"#,
            r#"<origin xyz="0 0 0.3" rpy="0 0 0.5"/>"#,
        ),
        ("J2TYPE", "prismatic"),
        (
            "J2LIMIT",
            r#"<limit lower="-0.5" upper="0.5" effort="50" velocity="2"/>"#,
        ),
        (
            "EXTRA",
            r#"<joint name="finger_joint" type="prismatic">
    <parent link="l2"/><child link="finger"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="j2" multiplier="0.5" offset="0.01"/>
  </joint>"#,
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kept_seed_is_what_make_seeds_writes() {
        let kept = crate::fuzz::dir().join("seeds/urdf_loader/arm.urdf");
        let kept = std::fs::read_to_string(&kept).expect("the arm.urdf seed");
        assert_eq!(fuzz_seed_arm(), kept);
    }

    #[test]
    fn every_placeholder_is_filled() {
        for s in [two_joint_arm(&[]), fuzz_seed_arm()] {
            for p in ["L2MASS", "L2IXX", "J2TYPE", "J2LIMIT", "EXTRA"] {
                assert!(!s.contains(p), "{p} left in {s}");
            }
        }
    }
}
