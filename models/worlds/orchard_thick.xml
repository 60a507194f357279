<!--
  orchard (written by scripts/gen-orchard, seed 12): three rows of fourteen thin poles
  (mark_1 … mark_42, radius 8 cm), gaps of 0.5-0.8 m drawn at random, the rows 2.5 m
  apart: a cluttered world where the gates of neighbouring poles overlap once the pose is
  uncertain, e.g. after the turn at the end of a row out of the poles' sight. No walls.
-->
<mujoco model="orchard">
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="20 20"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.1" material="floor" friction="1 0.005 0.0001"/>
    <geom name="mark_1" type="cylinder" pos="0.000 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_2" type="cylinder" pos="0.642 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_3" type="cylinder" pos="1.340 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_4" type="cylinder" pos="2.040 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_5" type="cylinder" pos="2.582 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_6" type="cylinder" pos="3.086 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_7" type="cylinder" pos="3.698 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_8" type="cylinder" pos="4.280 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_9" type="cylinder" pos="5.023 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_10" type="cylinder" pos="5.730 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_11" type="cylinder" pos="6.411 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_12" type="cylinder" pos="7.078 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_13" type="cylinder" pos="7.777 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_14" type="cylinder" pos="8.320 0.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_15" type="cylinder" pos="0.000 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_16" type="cylinder" pos="0.632 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_17" type="cylinder" pos="1.181 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_18" type="cylinder" pos="1.952 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_19" type="cylinder" pos="2.470 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_20" type="cylinder" pos="3.216 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_21" type="cylinder" pos="3.738 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_22" type="cylinder" pos="4.444 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_23" type="cylinder" pos="5.045 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_24" type="cylinder" pos="5.667 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_25" type="cylinder" pos="6.419 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_26" type="cylinder" pos="6.925 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_27" type="cylinder" pos="7.443 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_28" type="cylinder" pos="8.218 2.50 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_29" type="cylinder" pos="0.000 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_30" type="cylinder" pos="0.653 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_31" type="cylinder" pos="1.180 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_32" type="cylinder" pos="1.976 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_33" type="cylinder" pos="2.760 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_34" type="cylinder" pos="3.294 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_35" type="cylinder" pos="3.921 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_36" type="cylinder" pos="4.461 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_37" type="cylinder" pos="5.055 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_38" type="cylinder" pos="5.742 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_39" type="cylinder" pos="6.291 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_40" type="cylinder" pos="7.000 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_41" type="cylinder" pos="7.515 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_42" type="cylinder" pos="8.066 5.00 0.6" size="0.08 0.6" rgba="0.45 0.30 0.10 1"/>
  </worldbody>
</mujoco>
