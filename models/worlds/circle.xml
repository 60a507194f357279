<!--
  circle: the consistency literature's scene (Huang, Mourikis & Roumeliotis; rpng/ocekf-slam):
  twenty distinguishable poles, mark_1 … mark_20, alternately 8.5 m and 11.5 m from the centre,
  round a circle of radius 10 m that the robot drives lap after lap. No walls.
-->
<mujoco model="circle">
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="30 30"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.1" material="floor" friction="1 0.005 0.0001"/>
    <geom name="mark_1" type="cylinder" pos="8.500 0.000 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_2" type="cylinder" pos="10.937 3.554 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_3" type="cylinder" pos="6.877 4.996 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_4" type="cylinder" pos="6.760 9.304 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_5" type="cylinder" pos="2.627 8.084 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_6" type="cylinder" pos="0.000 11.500 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_7" type="cylinder" pos="-2.627 8.084 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_8" type="cylinder" pos="-6.760 9.304 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_9" type="cylinder" pos="-6.877 4.996 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_10" type="cylinder" pos="-10.937 3.554 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_11" type="cylinder" pos="-8.500 0.000 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_12" type="cylinder" pos="-10.937 -3.554 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_13" type="cylinder" pos="-6.877 -4.996 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_14" type="cylinder" pos="-6.760 -9.304 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_15" type="cylinder" pos="-2.627 -8.084 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_16" type="cylinder" pos="-0.000 -11.500 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_17" type="cylinder" pos="2.627 -8.084 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_18" type="cylinder" pos="6.760 -9.304 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_19" type="cylinder" pos="6.877 -4.996 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
    <geom name="mark_20" type="cylinder" pos="10.937 -3.554 0.6" size="0.08 0.6" rgba="0.80 0.30 0.10 1"/>
  </worldbody>
</mujoco>
