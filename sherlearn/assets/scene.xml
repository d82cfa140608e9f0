<!--
  The bimanual vessel-following setup of the source paper (Section III-B), in silico.
  World frame: eye centre at the origin, visual axis +z (towards the microscope).

  - a 12 mm eye hinged at its centre (three hinges with the orbit's stiffness and damping);
  - two sclerotomy ports 30 deg from the visual axis, on the right (+x) and the left (-x);
  - four coloured vessels on the retina (r = 11 mm) meeting at the posterior pole, each ending
    at a pin (sites vessel_<colour>_<k> and pin_<colour>, read by sherlearn.env.task);
  - the two SHERs (sher.xml, attached twice), placed so that at home each shaft passes
    through its port with 12 mm of insertion: right = SHER 2.1 (dominant), left = SHER 2.0,
    turned 180 deg about z;
  - a microscope camera on the visual axis.
  Physics at 1 kHz (implicitfast); the environment may change option.timestep.
  Contacts are off: the port (connect equalities), the retina and the pins are modelled
  explicitly, see sherlearn/env/sim.py. Constraint islands are off: both ports weld to the one
  eye, so there is a single island, and discovering it every step cost ~8 % of mj_step
  (trajectories identical either way, tests/test_sim_physics.py).
-->
<mujoco model="sher_bimanual_eye">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0">
    <flag contact="disable" island="disable"/>
  </option>
  <size memory="2M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0"/>
  </visual>
  <asset>
    <model name="sher" file="sher.xml"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.22 0.25" rgb2="0.25 0.27 0.3" width="64" height="64"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <default>
    <default class="vessel">
      <geom type="capsule" size="0.000075" contype="0" conaffinity="0" group="2"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 0.3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 -0.06" size="0.2 0.2 0.01" material="grid" contype="0" conaffinity="0"/>
    <camera name="microscope" pos="0 0 0.08" xyaxes="1 0 0 0 1 0" fovy="14"/>
    <camera name="overview" pos="0.0 -0.25 0.12" xyaxes="1 0 0 0 0.45 0.9" fovy="40"/>
    <body name="eye">
      <inertial pos="0 0 0" mass="0.0075" diaginertia="4.3e-7 4.3e-7 4.3e-7"/>
      <joint name="eye_rx" type="hinge" axis="1 0 0" stiffness="0.014" damping="4e-4" armature="1e-7"/>
      <joint name="eye_ry" type="hinge" axis="0 1 0" stiffness="0.014" damping="4e-4" armature="1e-7"/>
      <joint name="eye_rz" type="hinge" axis="0 0 1" stiffness="0.014" damping="4e-4" armature="1e-7"/>
      <!-- visual only; group 3 (hidden by default) so the microscope sees the fundus -->
      <geom name="sclera" type="sphere" size="0.012" rgba="0.95 0.93 0.9 0.25" contype="0" conaffinity="0" group="3"/>
      <geom name="fundus" type="cylinder" pos="0 0 -0.0112" size="0.0065 0.00005" rgba="0.85 0.42 0.25 1" contype="0" conaffinity="0" group="2"/>
      <site name="port_right" pos="0.006 0 0.0103923" size="0.0004" rgba="0 1 1 1"/>
      <site name="port_left" pos="-0.006 0 0.0103923" size="0.0004" rgba="0 1 1 1"/>
      <site name="intersection" pos="0 0 -0.011" size="0.0002" rgba="1 1 1 1"/>
      <site name="vessel_red_0" pos="0 0 -0.011" size="0.00005" rgba="0.85 0.1 0.1 1" group="4"/>
      <site name="vessel_red_1" pos="0.000524742 0.000535046 -0.0109744" size="0.00005" rgba="0.85 0.1 0.1 1" group="4"/>
      <site name="vessel_red_2" pos="0.00101547 0.00109769 -0.0108979" size="0.00005" rgba="0.85 0.1 0.1 1" group="4"/>
      <site name="vessel_red_3" pos="0.00143581 0.00171194 -0.0107707" size="0.00005" rgba="0.85 0.1 0.1 1" group="4"/>
      <site name="vessel_red_4" pos="0.00174523 0.00239442 -0.0105934" size="0.00005" rgba="0.85 0.1 0.1 1" group="4"/>
      <site name="vessel_red_5" pos="0.00189827 0.00315003 -0.010367" size="0.00005" rgba="0.85 0.1 0.1 1" group="4"/>
      <site name="vessel_red_6" pos="0.00184547 0.0039673 -0.0100923" size="0.00005" rgba="0.85 0.1 0.1 1" group="4"/>
      <geom class="vessel" fromto="0 0 -0.010945 0.000522119 0.000532371 -0.0109196" rgba="0.85 0.1 0.1 1"/>
      <geom class="vessel" fromto="0.000522119 0.000532371 -0.0109196 0.00101039 0.0010922 -0.0108434" rgba="0.85 0.1 0.1 1"/>
      <geom class="vessel" fromto="0.00101039 0.0010922 -0.0108434 0.00142863 0.00170338 -0.0107168" rgba="0.85 0.1 0.1 1"/>
      <geom class="vessel" fromto="0.00142863 0.00170338 -0.0107168 0.0017365 0.00238245 -0.0105405" rgba="0.85 0.1 0.1 1"/>
      <geom class="vessel" fromto="0.0017365 0.00238245 -0.0105405 0.00188877 0.00313428 -0.0103151" rgba="0.85 0.1 0.1 1"/>
      <geom class="vessel" fromto="0.00188877 0.00313428 -0.0103151 0.00183625 0.00394747 -0.0100418" rgba="0.85 0.1 0.1 1"/>
      <site name="pin_red" pos="0.00184547 0.0039673 -0.0100923" size="0.0004" rgba="0.85 0.1 0.1 1" type="sphere"/>
      <site name="vessel_green_0" pos="-0 0 -0.011" size="0.00005" rgba="0.1 0.75 0.2 1" group="4"/>
      <site name="vessel_green_1" pos="-0.000535046 0.000524742 -0.0109744" size="0.00005" rgba="0.1 0.75 0.2 1" group="4"/>
      <site name="vessel_green_2" pos="-0.00109769 0.00101547 -0.0108979" size="0.00005" rgba="0.1 0.75 0.2 1" group="4"/>
      <site name="vessel_green_3" pos="-0.00171194 0.00143581 -0.0107707" size="0.00005" rgba="0.1 0.75 0.2 1" group="4"/>
      <site name="vessel_green_4" pos="-0.00239442 0.00174523 -0.0105934" size="0.00005" rgba="0.1 0.75 0.2 1" group="4"/>
      <site name="vessel_green_5" pos="-0.00315003 0.00189827 -0.010367" size="0.00005" rgba="0.1 0.75 0.2 1" group="4"/>
      <site name="vessel_green_6" pos="-0.0039673 0.00184547 -0.0100923" size="0.00005" rgba="0.1 0.75 0.2 1" group="4"/>
      <geom class="vessel" fromto="-0 0 -0.010945 -0.000532371 0.000522119 -0.0109196" rgba="0.1 0.75 0.2 1"/>
      <geom class="vessel" fromto="-0.000532371 0.000522119 -0.0109196 -0.0010922 0.00101039 -0.0108434" rgba="0.1 0.75 0.2 1"/>
      <geom class="vessel" fromto="-0.0010922 0.00101039 -0.0108434 -0.00170338 0.00142863 -0.0107168" rgba="0.1 0.75 0.2 1"/>
      <geom class="vessel" fromto="-0.00170338 0.00142863 -0.0107168 -0.00238245 0.0017365 -0.0105405" rgba="0.1 0.75 0.2 1"/>
      <geom class="vessel" fromto="-0.00238245 0.0017365 -0.0105405 -0.00313428 0.00188877 -0.0103151" rgba="0.1 0.75 0.2 1"/>
      <geom class="vessel" fromto="-0.00313428 0.00188877 -0.0103151 -0.00394747 0.00183625 -0.0100418" rgba="0.1 0.75 0.2 1"/>
      <site name="pin_green" pos="-0.0039673 0.00184547 -0.0100923" size="0.0004" rgba="0.1 0.75 0.2 1" type="sphere"/>
      <site name="vessel_blue_0" pos="-0 -0 -0.011" size="0.00005" rgba="0.15 0.3 0.95 1" group="4"/>
      <site name="vessel_blue_1" pos="-0.000524742 -0.000535046 -0.0109744" size="0.00005" rgba="0.15 0.3 0.95 1" group="4"/>
      <site name="vessel_blue_2" pos="-0.00101547 -0.00109769 -0.0108979" size="0.00005" rgba="0.15 0.3 0.95 1" group="4"/>
      <site name="vessel_blue_3" pos="-0.00143581 -0.00171194 -0.0107707" size="0.00005" rgba="0.15 0.3 0.95 1" group="4"/>
      <site name="vessel_blue_4" pos="-0.00174523 -0.00239442 -0.0105934" size="0.00005" rgba="0.15 0.3 0.95 1" group="4"/>
      <site name="vessel_blue_5" pos="-0.00189827 -0.00315003 -0.010367" size="0.00005" rgba="0.15 0.3 0.95 1" group="4"/>
      <site name="vessel_blue_6" pos="-0.00184547 -0.0039673 -0.0100923" size="0.00005" rgba="0.15 0.3 0.95 1" group="4"/>
      <geom class="vessel" fromto="-0 -0 -0.010945 -0.000522119 -0.000532371 -0.0109196" rgba="0.15 0.3 0.95 1"/>
      <geom class="vessel" fromto="-0.000522119 -0.000532371 -0.0109196 -0.00101039 -0.0010922 -0.0108434" rgba="0.15 0.3 0.95 1"/>
      <geom class="vessel" fromto="-0.00101039 -0.0010922 -0.0108434 -0.00142863 -0.00170338 -0.0107168" rgba="0.15 0.3 0.95 1"/>
      <geom class="vessel" fromto="-0.00142863 -0.00170338 -0.0107168 -0.0017365 -0.00238245 -0.0105405" rgba="0.15 0.3 0.95 1"/>
      <geom class="vessel" fromto="-0.0017365 -0.00238245 -0.0105405 -0.00188877 -0.00313428 -0.0103151" rgba="0.15 0.3 0.95 1"/>
      <geom class="vessel" fromto="-0.00188877 -0.00313428 -0.0103151 -0.00183625 -0.00394747 -0.0100418" rgba="0.15 0.3 0.95 1"/>
      <site name="pin_blue" pos="-0.00184547 -0.0039673 -0.0100923" size="0.0004" rgba="0.15 0.3 0.95 1" type="sphere"/>
      <site name="vessel_yellow_0" pos="0 -0 -0.011" size="0.00005" rgba="0.95 0.85 0.1 1" group="4"/>
      <site name="vessel_yellow_1" pos="0.000535046 -0.000524742 -0.0109744" size="0.00005" rgba="0.95 0.85 0.1 1" group="4"/>
      <site name="vessel_yellow_2" pos="0.00109769 -0.00101547 -0.0108979" size="0.00005" rgba="0.95 0.85 0.1 1" group="4"/>
      <site name="vessel_yellow_3" pos="0.00171194 -0.00143581 -0.0107707" size="0.00005" rgba="0.95 0.85 0.1 1" group="4"/>
      <site name="vessel_yellow_4" pos="0.00239442 -0.00174523 -0.0105934" size="0.00005" rgba="0.95 0.85 0.1 1" group="4"/>
      <site name="vessel_yellow_5" pos="0.00315003 -0.00189827 -0.010367" size="0.00005" rgba="0.95 0.85 0.1 1" group="4"/>
      <site name="vessel_yellow_6" pos="0.0039673 -0.00184547 -0.0100923" size="0.00005" rgba="0.95 0.85 0.1 1" group="4"/>
      <geom class="vessel" fromto="0 -0 -0.010945 0.000532371 -0.000522119 -0.0109196" rgba="0.95 0.85 0.1 1"/>
      <geom class="vessel" fromto="0.000532371 -0.000522119 -0.0109196 0.0010922 -0.00101039 -0.0108434" rgba="0.95 0.85 0.1 1"/>
      <geom class="vessel" fromto="0.0010922 -0.00101039 -0.0108434 0.00170338 -0.00142863 -0.0107168" rgba="0.95 0.85 0.1 1"/>
      <geom class="vessel" fromto="0.00170338 -0.00142863 -0.0107168 0.00238245 -0.0017365 -0.0105405" rgba="0.95 0.85 0.1 1"/>
      <geom class="vessel" fromto="0.00238245 -0.0017365 -0.0105405 0.00313428 -0.00188877 -0.0103151" rgba="0.95 0.85 0.1 1"/>
      <geom class="vessel" fromto="0.00313428 -0.00188877 -0.0103151 0.00394747 -0.00183625 -0.0100418" rgba="0.95 0.85 0.1 1"/>
      <site name="pin_yellow" pos="0.0039673 -0.00184547 -0.0100923" size="0.0004" rgba="0.95 0.85 0.1 1" type="sphere"/>    </body>
    <frame name="right_mount" pos="0.0287761 0 -0.00460622">
      <attach model="sher" body="base" prefix="right/"/>
    </frame>
    <frame name="left_mount" pos="-0.0287761 0 -0.00460622" quat="0 0 0 1">
      <attach model="sher" body="base" prefix="left/"/>
    </frame>
  </worldbody>
  <equality>
    <connect name="port_right" site1="right/sleeve" site2="port_right" solref="0.002 1" solimp="0.998 0.999 0.001"/>
    <connect name="port_left" site1="left/sleeve" site2="port_left" solref="0.002 1" solimp="0.998 0.999 0.001"/>
  </equality>
</mujoco>
