<mujoco model="glass room">
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <geom name="wall_east" type="box" pos="2.1 0 0.5" size="0.1 3 0.5"/>
    <geom name="wall_west" type="box" pos="-1.6 0 0.5" size="0.1 3 0.5"/>
    <geom name="wall_north" type="box" pos="0 1.3 0.5" size="3 0.1 0.5"/>
    <geom name="wall_south" type="box" pos="0 -1.9 0.5" size="3 0.1 0.5"/>
    <geom name="glass" type="box" pos="1.0 0 0.5" size="0.01 0.5 0.5" group="4" rgba="0.6 0.8 0.9 0.3"/>
  </worldbody>
</mujoco>
