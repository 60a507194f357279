<mujoco model="shapes">
  <asset>
    <material name="clear" rgba="1 1 1 0"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="6 6 0.1"/>
    <geom name="wall" type="plane" pos="0 4.5 0.5" zaxis="0 -1 0" size="4 1 0.1"/>
    <geom name="ramp" type="plane" pos="0 -3.5 0.1" euler="-8 0 0" size="3 2 0.1" contype="0" conaffinity="0"/>
    <geom name="box" type="box" pos="2 0.5 0.3" euler="10 20 30" size="0.3 0.2 0.4"/>
    <geom name="cylinder" type="cylinder" pos="-1.5 1 0.3" euler="30 0 15" size="0.2 0.4"/>
    <geom name="capsule" type="capsule" pos="0.5 -2 0.3" euler="0 80 20" size="0.1 0.5"/>
    <geom name="sphere" type="sphere" pos="-2 -1.5 0.25" size="0.35"/>
    <geom name="ellipsoid" type="ellipsoid" pos="1.5 2.5 0.3" euler="0 0 40" size="0.5 0.2 0.3"/>
    <geom name="thin" type="cylinder" pos="-0.7 2.2 0.3" size="0.01 0.5"/>
    <geom name="glass" type="box" pos="3 -1 0.5" size="0.01 0.8 0.5" group="4" rgba="0.6 0.8 0.9 0.3"/>
    <geom name="ghost" type="box" pos="-3 1 0.5" size="0.2 0.2 0.5" rgba="1 0 0 0"/>
    <geom name="clear" type="box" pos="-3 -2.5 0.5" size="0.2 0.2 0.5" material="clear"/>
    <body name="crate" pos="3.5 2 0.3">
      <freejoint/>
      <geom type="box" size="0.25 0.25 0.25" euler="0 0 25"/>
    </body>
  </worldbody>
</mujoco>
