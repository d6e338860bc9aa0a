//! The paper's planar arm of Section 4 ((22)-(26): point masses at the link ends, both joints
//! about z, the arm along x at `q = 0`, gravity along -y) as a URDF, for any masses and
//! lengths: what `arms/planar-2link.urdf` holds for the paper's slave, and what the logs
//! publish as each arm's `robot_description`.

use crate::arm::ArmParams;
use crate::Side;

/// The URDF of `arm`, every link's name prefixed by `prefix` (`"master/"`: `master/base`,
/// `master/link1`, `master/link2`, `master/tip`).
pub fn planar_urdf(prefix: &str, arm: &ArmParams) -> String {
    let (l1, l2, m1, m2) = (arm.l1_m, arm.l2_m, arm.m1_kg, arm.m2_kg);
    let link = |name: &str, mass_at: Option<(f64, f64)>| {
        match mass_at {
        None => format!("  <link name=\"{prefix}{name}\"/>\n"),
        Some((x, m)) => format!(
            "  <link name=\"{prefix}{name}\">\n    <inertial>\n      <origin xyz=\"{x:?} 0 0\"/>\n      \
             <mass value=\"{m:?}\"/>\n      <inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" \
             izz=\"0\"/>\n    </inertial>\n  </link>\n"
        ),
    }
    };
    let joint = |name: &str, kind: &str, x: f64, parent: &str, child: &str| {
        let axis = if kind == "fixed" {
            String::new()
        } else {
            "    <axis xyz=\"0 0 1\"/>\n".to_string()
        };
        format!(
            "  <joint name=\"{prefix}{name}\" type=\"{kind}\">\n    <origin xyz=\"{x:?} 0 0\"/>\n    \
             <parent link=\"{prefix}{parent}\"/>\n    <child link=\"{prefix}{child}\"/>\n{axis}  </joint>\n"
        )
    };
    [
        "<?xml version=\"1.0\"?>\n<robot name=\"planar-2link\">\n".to_string(),
        link("base", None),
        link("link1", Some((l1, m1))),
        link("link2", Some((l2, m2))),
        link("tip", None),
        joint("q1", "continuous", 0.0, "base", "link1"),
        joint("q2", "continuous", l1, "link1", "link2"),
        joint("tip_joint", "fixed", l2, "link2", "tip"),
        "</robot>\n".to_string(),
    ]
    .concat()
}

/// `side`'s planar arm as a robot: its URDF (links prefixed `master/` or `slave/`) and the
/// chain from `<side>/base` to `<side>/tip` (what the MCAP log and the ROS 2 nodes publish).
pub fn side_robot(side: Side, arm: &ArmParams) -> (String, super::Chain) {
    let urdf = planar_urdf(&format!("{}/", side.name()), arm);
    let (base, tip) = (
        format!("{}/base", side.name()),
        format!("{}/tip", side.name()),
    );
    let chain =
        super::urdf::chain_from_str(&urdf, &base, &tip).expect("the planar arm's URDF is a chain");
    (urdf, chain)
}
