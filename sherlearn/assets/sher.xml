<!--
  Steady-Hand Eye Robot (SHER 2.0 / 2.1), one arm, in its base frame {S}.
  Used twice by scene.xml (attached with the prefixes right/ and left/).

  Joints: X, Y, Z prismatic stages, yaw about z_S, pitch about the yaw-rotated y axis; no roll
  (paper Section II-A). Geometry must agree with sherlearn/params.py (SherParams):
  pivot (0, 0, 0.10) m, tool length 0.10 m, tool tilt 15 deg (body "tool": 180 + 15 deg about y).
  The joints carry no MuJoCo limits on purpose: the safety layer keeps them in range, and the
  tests check that it does. Integrated-velocity actuators stand for the Galil joint-velocity servo;
  their ctrlrange is the joint speed limit.

  The FBG tool's sclerotomy model: a "sleeve" rides on the shaft (free insertion slide along
  -z_B, then two lateral slides along x_B and y_B with the port's stiffness and damping); the
  scene welds the sleeve to a port site on the eye with a connect equality. The lateral slides'
  passive force is the force the tool applies to the sclera, in {B}.
-->
<mujoco model="sher">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="sher">
      <joint armature="0.001" limited="false"/>
      <geom contype="0" conaffinity="0" group="1" rgba="0.72 0.74 0.78 1"/>
      <default class="prismatic">
        <joint type="slide" armature="0.01"/>
      </default>
      <default class="revolute">
        <joint type="hinge" armature="0.0005"/>
      </default>
      <default class="port">
        <joint type="slide" armature="0" stiffness="100" damping="0.5"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="sher">
      <geom type="box" size="0.015 0.02 0.004" pos="0.03 0 -0.004" rgba="0.3 0.3 0.35 1"/>
      <body name="x_stage">
        <joint name="x" class="prismatic" axis="1 0 0" range="-0.05 0.05"/>
        <inertial pos="0 0 0" mass="0.3" diaginertia="1e-4 1e-4 1e-4"/>
        <body name="y_stage">
          <joint name="y" class="prismatic" axis="0 1 0" range="-0.05 0.05"/>
          <inertial pos="0 0 0" mass="0.3" diaginertia="1e-4 1e-4 1e-4"/>
          <body name="z_stage">
            <joint name="z" class="prismatic" axis="0 0 1" range="-0.05 0.05"/>
            <inertial pos="0 0 0.05" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
            <geom type="capsule" fromto="0 0 0.02 0 0 0.1" size="0.004"/>
            <body name="yaw_link" pos="0 0 0.10">
              <joint name="yaw" class="revolute" axis="0 0 1" range="-0.5236 0.5236"/>
              <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
              <body name="pitch_link">
                <joint name="pitch" class="revolute" axis="0 1 0" range="-0.5236 0.5236"/>
                <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
                <geom type="cylinder" fromto="0 -0.006 0 0 0.006 0" size="0.005"/>
                <body name="tool" axisangle="0 1 0 3.403392041388943">
                  <inertial pos="0 0 0.05" mass="0.02" diaginertia="2e-5 2e-5 1e-6"/>
                  <geom name="handle" type="cylinder" fromto="0 0 0.0 0 0 0.05" size="0.003"/>
                  <geom name="shaft" type="capsule" fromto="0 0 0.05 0 0 0.1" size="0.00025"/>
                  <site name="handle_ft" pos="0 0 0.02"/>
                  <site name="tip" pos="0 0 0.1" size="0.0003" rgba="1 1 1 1"/>
                  <body name="sleeve_ins" pos="0 0 0.1">
                    <joint name="insertion" type="slide" axis="0 0 -1" damping="0.05" armature="0"/>
                    <inertial pos="0 0 0" mass="0.001" diaginertia="1e-9 1e-9 1e-9"/>
                    <body name="sleeve_x">
                      <joint name="port_x" class="port" axis="1 0 0"/>
                      <inertial pos="0 0 0" mass="0.001" diaginertia="1e-9 1e-9 1e-9"/>
                      <body name="sleeve">
                        <joint name="port_y" class="port" axis="0 1 0"/>
                        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-9 1e-9 1e-9"/>
                        <site name="sleeve" size="0.0002" rgba="1 0.5 0 1"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Galil-like servo on each joint: the command u is a joint velocity. An integrated-velocity
         position loop tracks the integral of u (no drift under the sclera load), and a velocity
         actuator on the same u adds damping with velocity feedforward, kv (u - q_dot), so the
         following error vanishes at constant speed. sim.py writes u to both. -->
    <intvelocity name="x" joint="x" kp="20000" ctrlrange="-0.012 0.012" actrange="-0.5 0.5"/>
    <intvelocity name="y" joint="y" kp="20000" ctrlrange="-0.012 0.012" actrange="-0.5 0.5"/>
    <intvelocity name="z" joint="z" kp="20000" ctrlrange="-0.012 0.012" actrange="-0.5 0.5"/>
    <intvelocity name="yaw" joint="yaw" kp="60" ctrlrange="-0.5236 0.5236" actrange="-3.2 3.2"/>
    <intvelocity name="pitch" joint="pitch" kp="60" ctrlrange="-0.5236 0.5236" actrange="-3.2 3.2"/>
    <velocity name="x_ff" joint="x" kv="300" ctrlrange="-0.012 0.012"/>
    <velocity name="y_ff" joint="y" kv="300" ctrlrange="-0.012 0.012"/>
    <velocity name="z_ff" joint="z" kv="300" ctrlrange="-0.012 0.012"/>
    <velocity name="yaw_ff" joint="yaw" kv="0.4" ctrlrange="-0.5236 0.5236"/>
    <velocity name="pitch_ff" joint="pitch" kv="0.4" ctrlrange="-0.5236 0.5236"/>
  </actuator>
</mujoco>
