<!-- The pouring scene of tddp-pouring (Yamaguchi & Atkeson 2015, Sec. IV, Fig. 4), in
     MuJoCo units (m, kg, s). A template: its brace fields are filled by scene.py, which also
     appends the balls. Slow world as in the original ODE simulator: g = 1 m/s^2.
     Surfaces other than the balls have friction {friction} (the ODE mu); the balls are
     frictionless (condim 1). Collision bits: balls 1/3; source, receiver, floor 2/3;
     gripper 4/2 (ignores balls). -->
<mujoco model="pouring">
  <compiler angle="radian" autolimits="true"/>
  <!-- Elliptic friction cones: with the pyramidal default, a box on the floor at friction
       0.001 jitters and hops (measured: the resting receiver rose 5 cm within 1 s). -->
  <option timestep="{timestep}" gravity="0 0 -1" integrator="implicitfast" cone="elliptic"
          iterations="50" tolerance="1e-6"{solver}>{flags}
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024"/>
  </visual>
  <default>
    <geom contype="2" conaffinity="3" friction="{friction} 0.005 0.0001" rgba="0.7 0.7 0.75 1"/>
    <default class="ball">
      <geom type="sphere" size="{ball_radius}" mass="{ball_mass}" contype="1" conaffinity="3"
            {ball_contact} priority="1" solref="{ball_solref}" solimp="0.9 0.95 0.001"
            rgba="0.9 0.3 0.1 1"/>
      <joint type="slide" damping="0" armature="0" limited="false"/>
    </default>
    <default class="source">
      <geom rgba="0.3 0.5 0.9 0.6"/>
    </default>
    <default class="receiver">
      <geom rgba="0.2 0.8 0.3 0.6"/>
    </default>
    <default class="gripper">
      <geom contype="4" conaffinity="2" margin="{gripper_gap}" gap="{gripper_gap}"
            rgba="0.3 0.3 0.3 1"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".9 .9 .9" rgb2=".8 .8 .8"
             width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>

  <worldbody>
    <light pos="0.3 -1 2" dir="-0.1 0.5 -1"/>
    <camera name="side" pos="0.35 -2.2 0.5" xyaxes="1 0 0 0 0.2 1"/>
    <camera name="top" pos="0.35 0 2.4" xyaxes="1 0 0 0 1 0"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="grid"/>

    <!-- The source container: a carriage on x/z slides, the container on a hinge about y
         at the pouring point (top outer edge of the +x wall, the mouth edge). -->
    <body name="carriage" pos="{pivot_x0} 0 {pivot_z0}" gravcomp="1">
      <joint name="slide_x" type="slide" axis="1 0 0" damping="0"/>
      <joint name="slide_z" type="slide" axis="0 0 1" damping="0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <body name="source" gravcomp="1">
        <joint name="tip" type="hinge" axis="0 1 0"/>
        <inertial pos="{src_com_x} 0 {src_com_z}" mass="1" diaginertia="0.05 0.05 0.05"/>
        <site name="pour_point" pos="0 0 0" size="0.01"/>
        <!-- inner volume: x in [-src_w - t, -t], |y| <= src_d/2, z in [-src_h, 0] -->
        <geom name="src_bottom" class="source" type="box" size="{src_bot_size}" pos="{src_bot_pos}"/>
        <geom name="src_wall_px" class="source" type="box" size="{src_px_size}" pos="{src_px_pos}"/>
        <geom name="src_wall_nx" class="source" type="box" size="{src_px_size}" pos="{src_nx_pos}"/>
        <geom name="src_wall_py" class="source" type="box" size="{src_py_size}" pos="{src_py_pos}"/>
        <geom name="src_wall_ny" class="source" type="box" size="{src_py_size}" pos="{src_ny_pos}"/>
        <!-- the four mouth lips: plates from the inner top edges, leaning 45 deg inwards -->
{src_lips}
        <!-- the gripper blocks: a joint-less child body, moved to the grasp height at reset -->
        <body name="gripper" pos="0 0 {gripper_z0}">
          <geom name="gripper_px" class="gripper" type="box" size="{grip_size}" pos="{grip_px_pos}"/>
          <geom name="gripper_nx" class="gripper" type="box" size="{grip_size}" pos="{grip_nx_pos}"/>
        </body>
      </body>
    </body>

    <!-- The receiver: a free box on the floor; body origin at the centre of its base. Its mass
         and the near-frictionless surfaces make a push send it sliding, as in ODE. -->
    <body name="receiver" pos="{rcv_x0} 0 0">
      <freejoint name="receiver"/>
      <inertial pos="0 0 {rcv_com_z}" mass="{rcv_mass}" diaginertia="{rcv_inertia}"/>
      <geom name="rcv_bottom" class="receiver" type="box" size="{rcv_bot_size}" pos="{rcv_bot_pos}"/>
      <geom name="rcv_wall_px" class="receiver" type="box" size="{rcv_px_size}" pos="{rcv_px_pos}"/>
      <geom name="rcv_wall_nx" class="receiver" type="box" size="{rcv_px_size}" pos="{rcv_nx_pos}"/>
      <geom name="rcv_wall_py" class="receiver" type="box" size="{rcv_py_size}" pos="{rcv_py_pos}"/>
      <geom name="rcv_wall_ny" class="receiver" type="box" size="{rcv_py_size}" pos="{rcv_ny_pos}"/>
    </body>
<!-- balls -->
  </worldbody>

  <actuator>
    <position name="x" joint="slide_x" kp="400" dampratio="1" forcerange="-100 100"/>
    <position name="z" joint="slide_z" kp="400" dampratio="1" forcerange="-100 100"/>
    <position name="tip" joint="tip" kp="100" dampratio="1" forcerange="-1000 1000"/>
  </actuator>
</mujoco>
