<mujoco model="one_wall">
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <geom name="wall" type="box" pos="2.05 0.5 0.5" size="0.05 3 0.5"/>
  </worldbody>
</mujoco>
