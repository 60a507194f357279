<mujoco model="room">
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <geom name="wall_east" type="box" pos="3.1 0 0.5" size="0.1 4 0.5"/>
    <geom name="wall_west" type="box" pos="-4.1 0 0.5" size="0.1 4 0.5"/>
    <geom name="wall_north" type="box" pos="0 4.1 0.5" size="4 0.1 0.5"/>
    <geom name="wall_south" type="box" pos="0 -4.1 0.5" size="4 0.1 0.5"/>
  </worldbody>
</mujoco>
