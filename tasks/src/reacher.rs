//! Reacher3D: a 7-DOF arm in the style of the gym Pusher arm (without the object), in front of
//! a table, with gravity off so that every goal in the box below can be held. The three bodies that
//! only carry a joint get a small explicit inertia (0.1 kg).
//!
//! Joints, base to tip: shoulder pan (z), shoulder lift (y), upper-arm roll (x), elbow flex (y),
//! forearm roll (x), wrist flex (y), wrist roll (x). Segment lengths 0.1 (shoulder offset),
//! 0.4 (upper arm), 0.321 (forearm), 0.12 (hand to tip): the tip starts at (0.941, 0, 0).

use crate::mjcf::{self, RobotParts};

/// Joint count: `qpos` and `qvel` have 7 entries each.
pub(crate) const NQ: usize = 7;
/// Training and evaluation goals: uniform in this box above the table top (z = -0.3).
pub(crate) const GOAL_BOX: ([f64; 3], [f64; 3]) = ([0.35, -0.4, -0.2], [0.75, 0.4, 0.2]);

/// The complete MJCF of Reacher3D.
pub(crate) fn mjcf() -> String {
    let robot = RobotParts {
        compiler: r#"angle="degree" inertiafromgeom="true""#,
        option: r#"timestep="0.01" gravity="0 0 0""#,
        defaults: String::from(
            r#"    <joint type="hinge" armature="0.1" damping="1" limited="true"/>
    <geom type="capsule" contype="0" conaffinity="0" density="300" rgba="0.5 0.5 0.8 1"/>
"#,
        ),
        body: String::from(
            r#"    <body name="shoulder_pan" pos="0 0 0">
      <joint name="shoulder_pan" axis="0 0 1" range="-130 100"/>
      <geom name="shoulder_geom" fromto="0 0 -0.1 0 0 0.1" size="0.1"/>
      <body name="shoulder_lift" pos="0.1 0 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
        <joint name="shoulder_lift" axis="0 1 0" range="-30 80"/>
        <body name="upper_arm" pos="0 0 0">
          <joint name="upper_arm_roll" axis="1 0 0" range="-85 97"/>
          <geom name="upper_arm_geom" fromto="0 0 0 0.4 0 0" size="0.06"/>
          <body name="elbow" pos="0.4 0 0">
            <inertial pos="0 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
            <joint name="elbow_flex" axis="0 1 0" range="-133 0"/>
            <body name="forearm" pos="0 0 0">
              <joint name="forearm_roll" axis="1 0 0" limited="false"/>
              <geom name="forearm_geom" fromto="0 0 0 0.291 0 0" size="0.05"/>
              <body name="wrist" pos="0.321 0 0">
                <inertial pos="0 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
                <joint name="wrist_flex" axis="0 1 0" range="-63 0"/>
                <body name="hand" pos="0 0 0">
                  <joint name="wrist_roll" axis="1 0 0" limited="false"/>
                  <geom name="hand_geom" fromto="0 0 0 0.1 0 0" size="0.03"/>
                  <site name="tip" pos="0.12 0 0" size="0.02"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
"#,
        ),
        actuators: [
            "shoulder_pan",
            "shoulder_lift",
            "upper_arm_roll",
            "elbow_flex",
            "forearm_roll",
            "wrist_flex",
            "wrist_roll",
        ]
        .iter()
        .map(|j| {
            format!(
                "    <motor name=\"{j}_motor\" joint=\"{j}\" gear=\"1\" ctrllimited=\"true\" ctrlrange=\"-20 20\"/>\n"
            )
        })
        .collect(),
    };
    let world = r#"    <geom name="floor" type="plane" pos="0 0 -0.75" size="4 4 0.1" contype="1" conaffinity="1" rgba="0.8 0.9 0.8 1"/>
    <geom name="table" type="box" pos="0.5 0 -0.35" size="0.6 0.8 0.05" contype="1" conaffinity="1" rgba="0.6 0.6 0.6 1"/>
"#;
    mjcf::document("reacher3d", &robot, world)
}
