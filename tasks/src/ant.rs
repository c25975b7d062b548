//! The quadruped ant of the HRL literature, written from the facts in `tasks.md`.
//!
//! Torso sphere (radius 0.25) on a free joint at z = 0.75; four legs along the diagonals, each a
//! hip segment, a thigh and a shin (capsules of radius 0.08 reaching 0.2, 0.2 and 0.4 further in
//! x and y); a hip hinge about z (-30..30 degrees) and an ankle hinge about the horizontal axis
//! perpendicular to the leg; eight motors of gear 1.

use std::fmt::Write;

use crate::mjcf::RobotParts;

/// `qpos` entries of the ant: free joint (7) + 8 hinges.
pub(crate) const NQ: usize = 15;
/// `qvel` entries of the ant: free joint (6) + 8 hinges.
pub(crate) const NV: usize = 14;

/// One leg: its name, diagonal direction (signs of x and y), ankle axis and ankle range.
struct Leg {
    name: &'static str,
    dir: [f64; 2],
    ankle_axis: [f64; 2],
    ankle_range_deg: [i32; 2],
}

const LEGS: [Leg; 4] = [
    Leg {
        name: "front_left",
        dir: [1.0, 1.0],
        ankle_axis: [-1.0, 1.0],
        ankle_range_deg: [30, 70],
    },
    Leg {
        name: "front_right",
        dir: [-1.0, 1.0],
        ankle_axis: [1.0, 1.0],
        ankle_range_deg: [-70, -30],
    },
    Leg {
        name: "back_left",
        dir: [-1.0, -1.0],
        ankle_axis: [-1.0, 1.0],
        ankle_range_deg: [-70, -30],
    },
    Leg {
        name: "back_right",
        dir: [1.0, -1.0],
        ankle_axis: [1.0, 1.0],
        ankle_range_deg: [30, 70],
    },
];

/// The ant's MJCF parts; motors have ctrl range `[-ctrl_range, ctrl_range]`.
pub(crate) fn parts(ctrl_range: f64) -> RobotParts {
    let mut body = String::from(
        r#"    <body name="torso" pos="0 0 0.75">
      <geom name="torso_geom" type="sphere" size="0.25"/>
      <joint name="root" type="free" armature="0" damping="0" limited="false" margin="0.01"/>
"#,
    );
    let mut actuators = String::new();
    for Leg {
        name,
        dir: [sx, sy],
        ankle_axis: [ax, ay],
        ankle_range_deg: [lo, hi],
    } in LEGS
    {
        let (hx, hy) = (0.2 * sx, 0.2 * sy);
        let (shx, shy) = (0.4 * sx, 0.4 * sy);
        let _ = write!(
            body,
            r#"      <body name="{name}_leg" pos="0 0 0">
        <geom name="{name}_hip_geom" type="capsule" fromto="0 0 0 {hx} {hy} 0"/>
        <body name="{name}_thigh" pos="{hx} {hy} 0">
          <joint name="{name}_hip" type="hinge" axis="0 0 1" range="-30 30"/>
          <geom name="{name}_thigh_geom" type="capsule" fromto="0 0 0 {hx} {hy} 0"/>
          <body name="{name}_shin" pos="{hx} {hy} 0">
            <joint name="{name}_ankle" type="hinge" axis="{ax} {ay} 0" range="{lo} {hi}"/>
            <geom name="{name}_shin_geom" type="capsule" fromto="0 0 0 {shx} {shy} 0"/>
          </body>
        </body>
      </body>
"#
        );
        for joint in ["hip", "ankle"] {
            let _ = writeln!(
                actuators,
                r#"    <motor name="{name}_{joint}_motor" joint="{name}_{joint}" gear="1" ctrllimited="true" ctrlrange="-{ctrl_range} {ctrl_range}"/>"#
            );
        }
    }
    body.push_str("    </body>\n");
    RobotParts {
        compiler: r#"angle="degree" inertiafromgeom="true""#,
        option: r#"timestep="0.02" integrator="RK4""#,
        defaults: String::from(
            r#"    <joint armature="1" damping="1" limited="true"/>
    <geom type="capsule" size="0.08" density="5" friction="1 0.5 0.5" margin="0.01" condim="3" contype="1" conaffinity="0" rgba="0.8 0.6 0.4 1"/>
"#,
        ),
        body,
        actuators,
    }
}
