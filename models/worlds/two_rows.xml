<!--
  two_rows: the lecture's scene (seed 000). Eight distinguishable marks, thin poles named
  mark_1 … mark_8, in two rows of four either side of a 2.5 m lane, with room to drive past them,
  turn round the far end and come back to mark_1. No walls: the lidar sees only the poles.
  Geom group 3 is reserved for the robot.
-->
<mujoco model="two_rows">
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="20 20"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="30 30 0.1" material="floor" friction="1 0.005 0.0001"/>
    <geom name="mark_1" type="cylinder" pos="0.0 1.25 0.6" size="0.08 0.6" rgba="0.90 0.10 0.10 1"/>
    <geom name="mark_2" type="cylinder" pos="2.5 1.25 0.6" size="0.08 0.6" rgba="0.10 0.70 0.10 1"/>
    <geom name="mark_3" type="cylinder" pos="5.0 1.25 0.6" size="0.08 0.6" rgba="0.10 0.20 0.90 1"/>
    <geom name="mark_4" type="cylinder" pos="7.5 1.25 0.6" size="0.08 0.6" rgba="0.90 0.80 0.10 1"/>
    <geom name="mark_5" type="cylinder" pos="0.0 -1.25 0.6" size="0.08 0.6" rgba="0.80 0.10 0.80 1"/>
    <geom name="mark_6" type="cylinder" pos="2.5 -1.25 0.6" size="0.08 0.6" rgba="0.10 0.80 0.80 1"/>
    <geom name="mark_7" type="cylinder" pos="5.0 -1.25 0.6" size="0.08 0.6" rgba="0.95 0.50 0.10 1"/>
    <geom name="mark_8" type="cylinder" pos="7.5 -1.25 0.6" size="0.08 0.6" rgba="0.40 0.25 0.10 1"/>
  </worldbody>
</mujoco>
