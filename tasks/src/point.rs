//! The point mass of PointMaze: a sphere of radius 0.5 on slide x, slide y and a hinge about z.
//!
//! It has no actuators. An action `(forward, turn)` in `[-1, 1]^2` is applied in the body frame
//! as the velocity of the coming control step: the point turns by `0.25 * turn` radians and
//! moves `forward` length units along its heading per control step (the convention of the
//! HIRO point maze), while MuJoCo's contacts keep it out of the walls. The sphere floats 0.1
//! above the floor, so the floor exerts no friction.

use crate::mjcf::RobotParts;

/// `qpos` (and `qvel`) entries of the point: x, y, heading.
pub(crate) const NQ: usize = 3;
/// Observation size: x, y, cos and sin of the heading, then the three velocities. The heading
/// is unlimited (the point may turn many times), so it is observed on the unit circle.
pub(crate) const OBS_DIM: usize = 7;
/// Largest turn per control step, in radians.
pub(crate) const MAX_TURN: f64 = 0.25;

/// The point's MJCF parts.
pub(crate) fn parts() -> RobotParts {
    RobotParts {
        compiler: r#"angle="degree" inertiafromgeom="true""#,
        option: r#"timestep="0.02""#,
        defaults: String::from(
            r#"    <joint armature="0" damping="0" limited="false"/>
    <geom condim="3" friction="1 0.5 0.5" contype="1" conaffinity="0"/>
"#,
        ),
        body: String::from(
            r#"    <body name="torso" pos="0 0 0.6">
      <joint name="slide_x" type="slide" axis="1 0 0"/>
      <joint name="slide_y" type="slide" axis="0 1 0"/>
      <joint name="heading" type="hinge" axis="0 0 1"/>
      <geom name="point_geom" type="sphere" size="0.5" mass="1" rgba="0.9 0.3 0.3 1"/>
      <geom name="heading_marker" type="box" pos="0.5 0 0" size="0.2 0.05 0.05" mass="0.01" contype="0" conaffinity="0"/>
    </body>
"#,
        ),
        actuators: String::new(),
    }
}
