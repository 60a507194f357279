<!--
  loop: a 1.6 m wide corridor running round a 10 m x 6 m block (outer faces at x = ±6,
  y = ±4; the block's faces at x = ±4.4, y = ±2.4), with a dog-leg at 45° across the north-east
  corner and two poles in the west corridor. Walls are 0.1 m thick boxes, 1 m high; poles are
  0.08 m cylinders. A loop of straight walls of three orientations, for line SLAM with a loop
  closure, and for mixing poles and walls in one map.
-->
<mujoco model="loop">
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="12 12"/>
    <material name="wall" rgba="0.80 0.78 0.70 1"/>
  </asset>
  <default>
    <default class="wall">
      <geom type="box" material="wall"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 10 0.1" material="floor" friction="1 0.005 0.0001"/>

    <!-- outer walls -->
    <geom name="outer_north" class="wall" pos="-0.8 4.05 0.5" size="5.3 0.05 0.5"/>
    <geom name="outer_south" class="wall" pos="0 -4.05 0.5" size="6.1 0.05 0.5"/>
    <geom name="outer_east" class="wall" pos="6.05 -0.8 0.5" size="0.05 3.3 0.5"/>
    <geom name="outer_west" class="wall" pos="-6.05 0 0.5" size="0.05 4.0 0.5"/>
    <!-- the 45° dog-leg closing the north-east corner: from (4.5, 4.1) to (6.1, 2.5) -->
    <geom name="outer_diagonal" class="wall" pos="5.3 3.3 0.5" size="1.13 0.05 0.5" euler="0 0 -45"/>

    <!-- the inner block -->
    <geom name="block_north" class="wall" pos="0 2.35 0.5" size="4.4 0.05 0.5"/>
    <geom name="block_south" class="wall" pos="0 -2.35 0.5" size="4.4 0.05 0.5"/>
    <geom name="block_east" class="wall" pos="4.35 0 0.5" size="0.05 2.3 0.5"/>
    <geom name="block_west" class="wall" pos="-4.35 0 0.5" size="0.05 2.3 0.5"/>

    <!-- poles in the west corridor -->
    <geom name="pole_1" type="cylinder" pos="-5.6 1.0 0.6" size="0.08 0.6" rgba="0.90 0.10 0.10 1"/>
    <geom name="pole_2" type="cylinder" pos="-5.6 -1.5 0.6" size="0.08 0.6" rgba="0.10 0.20 0.90 1"/>
  </worldbody>
</mujoco>
