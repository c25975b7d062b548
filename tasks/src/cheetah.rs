//! HalfCheetahHurdle: the planar half cheetah (root slide x, slide z, hinge y; six actuated
//! hinges of the back and front thigh, shin and foot) in front of a fixed hurdle.
//!
//! The physical values (segment placements, joint stiffness and damping, motor gears) are those
//! of the gym HalfCheetah that the literature uses, written out here; the hurdle is a box
//! centred at x = 2, 0.35 high, 0.1 thick, spanning the track in y. Geom density 661 gives
//! the gym model's total mass of 14.

use std::fmt::Write;

use crate::mjcf::{self, RobotParts};

/// `qpos` (and `qvel`) entries: rootx, rootz, rooty and six hinges.
pub(crate) const NQ: usize = 9;

/// One limb segment: name, body offset from its parent, geom position, geom axis-angle (radians
/// about y), capsule half-length, joint range (radians), stiffness, damping, motor gear.
struct Segment {
    name: &'static str,
    body_pos: [f64; 3],
    geom_pos: [f64; 3],
    geom_angle: f64,
    half_len: f64,
    range: [f64; 2],
    stiffness: f64,
    damping: f64,
    gear: f64,
}

const fn seg(
    name: &'static str,
    body_pos: [f64; 3],
    geom_pos: [f64; 3],
    geom_angle: f64,
    half_len: f64,
    range: [f64; 2],
    [stiffness, damping, gear]: [f64; 3],
) -> Segment {
    Segment {
        name,
        body_pos,
        geom_pos,
        geom_angle,
        half_len,
        range,
        stiffness,
        damping,
        gear,
    }
}

/// The back leg then the front leg, each thigh → shin → foot.
const LEGS: [[Segment; 3]; 2] = [
    [
        seg(
            "bthigh",
            [-0.5, 0.0, 0.0],
            [0.1, 0.0, -0.13],
            -3.8,
            0.145,
            [-0.52, 1.05],
            [240.0, 6.0, 120.0],
        ),
        seg(
            "bshin",
            [0.16, 0.0, -0.25],
            [-0.14, 0.0, -0.07],
            -2.03,
            0.15,
            [-0.785, 0.785],
            [180.0, 4.5, 90.0],
        ),
        seg(
            "bfoot",
            [-0.28, 0.0, -0.14],
            [0.03, 0.0, -0.097],
            -0.27,
            0.094,
            [-0.4, 0.785],
            [120.0, 3.0, 60.0],
        ),
    ],
    [
        seg(
            "fthigh",
            [0.5, 0.0, 0.0],
            [-0.07, 0.0, -0.12],
            0.52,
            0.133,
            [-1.0, 0.7],
            [180.0, 4.5, 120.0],
        ),
        seg(
            "fshin",
            [-0.14, 0.0, -0.24],
            [0.065, 0.0, -0.09],
            -0.6,
            0.106,
            [-1.2, 0.87],
            [120.0, 3.0, 60.0],
        ),
        seg(
            "ffoot",
            [0.13, 0.0, -0.18],
            [0.045, 0.0, -0.07],
            -0.6,
            0.07,
            [-0.5, 0.5],
            [60.0, 1.5, 30.0],
        ),
    ],
];

fn v3([x, y, z]: [f64; 3]) -> String {
    format!("{x} {y} {z}")
}

/// The complete MJCF of HalfCheetahHurdle.
pub(crate) fn mjcf() -> String {
    let mut body = String::from(
        r#"    <body name="torso" pos="0 0 0.7">
      <joint name="rootx" type="slide" axis="1 0 0" armature="0" damping="0" stiffness="0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" armature="0" damping="0" stiffness="0" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" armature="0" damping="0" stiffness="0" limited="false"/>
      <geom name="torso_geom" type="capsule" fromto="-0.5 0 0 0.5 0 0" size="0.046"/>
      <geom name="head_geom" type="capsule" pos="0.6 0 0.1" axisangle="0 1 0 0.87" size="0.046 0.15"/>
"#,
    );
    let mut actuators = String::new();
    for leg in &LEGS {
        for (depth, s) in leg.iter().enumerate() {
            let pad = "  ".repeat(depth + 3);
            let _ = write!(
                body,
                r#"{pad}<body name="{n}" pos="{bp}">
{pad}  <joint name="{n}" type="hinge" axis="0 1 0" range="{r0} {r1}" stiffness="{k}" damping="{d}"/>
{pad}  <geom name="{n}_geom" type="capsule" pos="{gp}" axisangle="0 1 0 {a}" size="0.046 {l}"/>
"#,
                n = s.name,
                bp = v3(s.body_pos),
                gp = v3(s.geom_pos),
                r0 = s.range[0],
                r1 = s.range[1],
                k = s.stiffness,
                d = s.damping,
                a = s.geom_angle,
                l = s.half_len,
            );
            let _ = writeln!(
                actuators,
                r#"    <motor name="{n}_motor" joint="{n}" gear="{g}" ctrllimited="true" ctrlrange="-1 1"/>"#,
                n = s.name,
                g = s.gear
            );
        }
        for depth in (0..leg.len()).rev() {
            let _ = writeln!(body, "{}</body>", "  ".repeat(depth + 3));
        }
    }
    body.push_str("    </body>\n");
    let robot = RobotParts {
        compiler: r#"angle="radian" inertiafromgeom="true""#,
        option: r#"timestep="0.01" gravity="0 0 -9.81""#,
        defaults: String::from(
            r#"    <joint armature="0.1" damping="0.01" stiffness="8" limited="true" solimplimit="0 0.8 0.03" solreflimit="0.02 1"/>
    <geom contype="1" conaffinity="0" condim="3" density="661" friction="0.4 0.1 0.1" solimp="0 0.8 0.01" solref="0.02 1" rgba="0.8 0.6 0.4 1"/>
"#,
        ),
        body,
        actuators,
    };
    let world = r#"    <geom name="floor" type="plane" pos="0 0 0" size="40 40 40" contype="1" conaffinity="1" rgba="0.8 0.9 0.8 1"/>
    <geom name="hurdle" type="box" pos="2 0 0.175" size="0.05 1 0.175" contype="1" conaffinity="1" rgba="0.7 0.5 0.3 1"/>
"#;
    mjcf::document("halfcheetah-hurdle", &robot, world)
}
