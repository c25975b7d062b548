//! Assembling one MJCF document from a robot's parts and a world.

/// The pieces of MJCF a robot contributes to a task's model.
pub(crate) struct RobotParts {
    /// Attributes of `<compiler>`, e.g. `angle="degree"`.
    pub compiler: &'static str,
    /// Attributes of `<option>`, e.g. `timestep="0.02" integrator="RK4"`.
    pub option: &'static str,
    /// The contents of the top-level `<default>` element.
    pub defaults: String,
    /// The robot's top-level `<body>` element(s), placed first in `<worldbody>` so that its
    /// joints come first in `qpos` and `qvel`.
    pub body: String,
    /// The contents of `<actuator>`.
    pub actuators: String,
}

/// Writes a complete MJCF document: the robot first, then the world geoms and bodies.
pub(crate) fn document(model: &str, robot: &RobotParts, world: &str) -> String {
    format!(
        r#"<mujoco model="{model}">
  <compiler {compiler}/>
  <option {option}/>
  <default>
{defaults}  </default>
  <worldbody>
    <light directional="true" pos="0 0 20" dir="0 0 -1"/>
{body}{world}  </worldbody>
  <actuator>
{actuators}  </actuator>
</mujoco>
"#,
        compiler = robot.compiler,
        option = robot.option,
        defaults = robot.defaults,
        body = robot.body,
        actuators = robot.actuators,
    )
}
