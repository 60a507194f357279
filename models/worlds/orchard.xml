<!--
  orchard: three rows of fourteen thin poles (mark_1 … mark_42, radius 5 cm) 0.6 m apart, the rows
  2.5 m apart: a cluttered world where the gates of neighbouring poles overlap once the heading
  is uncertain, e.g. after the turn at the end of a row. No walls.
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
    <geom name="mark_1" type="cylinder" pos="0.00 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_2" type="cylinder" pos="0.60 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_3" type="cylinder" pos="1.20 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_4" type="cylinder" pos="1.80 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_5" type="cylinder" pos="2.40 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_6" type="cylinder" pos="3.00 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_7" type="cylinder" pos="3.60 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_8" type="cylinder" pos="4.20 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_9" type="cylinder" pos="4.80 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_10" type="cylinder" pos="5.40 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_11" type="cylinder" pos="6.00 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_12" type="cylinder" pos="6.60 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_13" type="cylinder" pos="7.20 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_14" type="cylinder" pos="7.80 0.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_15" type="cylinder" pos="0.00 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_16" type="cylinder" pos="0.60 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_17" type="cylinder" pos="1.20 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_18" type="cylinder" pos="1.80 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_19" type="cylinder" pos="2.40 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_20" type="cylinder" pos="3.00 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_21" type="cylinder" pos="3.60 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_22" type="cylinder" pos="4.20 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_23" type="cylinder" pos="4.80 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_24" type="cylinder" pos="5.40 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_25" type="cylinder" pos="6.00 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_26" type="cylinder" pos="6.60 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_27" type="cylinder" pos="7.20 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_28" type="cylinder" pos="7.80 2.50 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_29" type="cylinder" pos="0.00 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_30" type="cylinder" pos="0.60 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_31" type="cylinder" pos="1.20 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_32" type="cylinder" pos="1.80 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_33" type="cylinder" pos="2.40 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_34" type="cylinder" pos="3.00 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_35" type="cylinder" pos="3.60 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_36" type="cylinder" pos="4.20 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_37" type="cylinder" pos="4.80 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_38" type="cylinder" pos="5.40 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_39" type="cylinder" pos="6.00 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_40" type="cylinder" pos="6.60 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_41" type="cylinder" pos="7.20 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
    <geom name="mark_42" type="cylinder" pos="7.80 5.00 0.6" size="0.05 0.6" rgba="0.45 0.30 0.10 1"/>
  </worldbody>
</mujoco>
