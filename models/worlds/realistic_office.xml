<!--
  realistic_office: the office (office.xml) with everything of office_realistic.xml,
  office_slippery.xml and office_people.xml at once: glass (the north rooms' divider north of
  its door, a partition in the south room's east end; geom group 4, seen through by the lidar),
  the polished strip across the corridor (friction 0.15, contact priority 2) and two people
  walking (mocap bodies moved by the scenario's [[walkers]], not collided with).
  For scenarios/realistic_office.toml.

  office: a 12 m x 8 m floor with an east-west corridor (y in [-1, 1]), two rooms to the north
  split by a wall with a door, one large room to the south, a wall at 30° in the north-east room
  and a rotated pillar in the south room: straight walls of several orientations, for line
  features. Walls are 0.1 m thick boxes, 1 m high. Doors are 1 m wide. Geom group 3 is reserved
  for the robot.
-->
<mujoco model="office">
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="12 12"/>
    <material name="wall" rgba="0.80 0.78 0.70 1"/>
    <material name="glass" rgba="0.6 0.8 0.9 0.3"/>
  </asset>
  <default>
    <default class="wall">
      <geom type="box" material="wall"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 10 0.1" material="floor" friction="1 0.005 0.0001"/>

    <!-- outer walls; inner faces at x = ±6, y = ±4 -->
    <geom name="wall_north" class="wall" pos="0 4.05 0.5" size="6.1 0.05 0.5"/>
    <geom name="wall_south" class="wall" pos="0 -4.05 0.5" size="6.1 0.05 0.5"/>
    <geom name="wall_east" class="wall" pos="6.05 0 0.5" size="0.05 4.0 0.5"/>
    <geom name="wall_west" class="wall" pos="-6.05 0 0.5" size="0.05 4.0 0.5"/>

    <!-- corridor north side, y in [1, 1.1]; doors at x in [-3.5, -2.5] and [2.5, 3.5] -->
    <geom name="corridor_n_west" class="wall" pos="-4.75 1.05 0.5" size="1.25 0.05 0.5"/>
    <geom name="corridor_n_mid" class="wall" pos="0 1.05 0.5" size="2.5 0.05 0.5"/>
    <geom name="corridor_n_east" class="wall" pos="4.75 1.05 0.5" size="1.25 0.05 0.5"/>

    <!-- corridor south side, y in [-1.1, -1]; door at x in [-0.5, 0.5] -->
    <geom name="corridor_s_west" class="wall" pos="-3.25 -1.05 0.5" size="2.75 0.05 0.5"/>
    <geom name="corridor_s_east" class="wall" pos="3.25 -1.05 0.5" size="2.75 0.05 0.5"/>

    <!-- divider between the north rooms, x in [-0.05, 0.05]; door at y in [2.2, 3.2] -->
    <geom name="divider_south" class="wall" pos="0 1.65 0.5" size="0.05 0.55 0.5"/>
    <geom name="divider_north" class="wall" pos="0 3.6 0.5" size="0.05 0.4 0.5" group="4" material="glass"/>

    <!-- a wall at 30° in the north-east room -->
    <geom name="slanted_wall" class="wall" pos="4.6 3.0 0.5" size="0.8 0.05 0.5" euler="0 0 30"/>

    <!-- a glass partition in the south room's east end -->
    <geom name="glass_partition" class="wall" pos="4.5 -3.0 0.5" size="0.02 1.0 0.5" group="4" material="glass"/>

    <!-- the polished strip -->
    <geom name="polished_strip" type="box" pos="0 0 0.0005" size="1.0 1.0 0.0005" friction="0.15 0.005 0.0001" priority="2" rgba="0.92 0.92 0.97 1"/>

    <!-- people: walker_1 along the corridor's south side, walker_2 across the south room -->
    <body name="walker_1" mocap="true" pos="-4 -0.6 0">
      <geom name="person_1" type="cylinder" size="0.2 0.85" pos="0 0 0.85" contype="0" conaffinity="0" rgba="0.9 0.4 0.2 1"/>
    </body>
    <body name="walker_2" mocap="true" pos="-2 -3.3 0">
      <geom name="person_2" type="cylinder" size="0.2 0.85" pos="0 0 0.85" contype="0" conaffinity="0" rgba="0.2 0.6 0.9 1"/>
    </body>

    <!-- a pillar rotated by 20° in the south room -->
    <geom name="pillar" class="wall" pos="-3.0 -2.6 0.5" size="0.3 0.3 0.5" euler="0 0 20"/>
  </worldbody>
</mujoco>
