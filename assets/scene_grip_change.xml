<!-- Variant of scene.xml: the ground's grip halves at world x = 0.30 m, where the centre of mass is after 0.25 m
     of the 0.5 m course (0.05 m start). Each mass's F_sigma halves once it stands past the line (the
     `grip_change` numeric: x in m, factor), a slippery strip that the crawler meets mid-course. -->
<mujoco>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1=".4 .6 .8" rgb2="0 0 0" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1=".86 .86 .82" rgb2=".62 .64 .66"
             width="200" height="200" mark="edge" markrgb=".45 .45 .45"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
    <material name="mark" rgba=".15 .15 .15 1"/>
    <material name="goal" rgba=".1 .7 .2 1"/>
    <material name="wall" rgba=".55 .6 .7 1"/>
    <material name="slippery" rgba=".55 .75 .95 0.6"/>
  </asset>

  <visual>
    <headlight ambient=".4 .4 .4" diffuse=".6 .6 .6" specular="0 0 0"/>
    <rgba haze=".15 .25 .35 1"/>
    <global offwidth="640" offheight="480"/>
  </visual>

  <custom>
    <numeric name="grip_change" data="0.3 0.5"/>
  </custom>

  <worldbody>
    <light pos="0.3 -0.5 1.5" dir="0 0.3 -1" diffuse=".5 .5 .5"/>
    <!-- Grid squares are 0.1 m; the flat marks every 0.1 m never cross a TOF ray. -->
    <geom name="floor" type="plane" size="3 0.5 0.05" pos="1 0 0" material="floor"/>
    <geom name="mark_0" type="box" size="0.002 0.08 0.0005" pos="0.05 0 0.0005" material="mark"/>
    <geom name="mark_1" type="box" size="0.002 0.08 0.0005" pos="0.15 0 0.0005" material="mark"/>
    <geom name="mark_2" type="box" size="0.002 0.08 0.0005" pos="0.25 0 0.0005" material="mark"/>
    <geom name="mark_3" type="box" size="0.002 0.08 0.0005" pos="0.35 0 0.0005" material="mark"/>
    <geom name="mark_4" type="box" size="0.002 0.08 0.0005" pos="0.45 0 0.0005" material="mark"/>
    <!-- Goal: the centre of mass starts at x = 0.05 and must reach 0.55. -->
    <geom name="goal_line" type="box" size="0.006 0.12 0.0008" pos="0.55 0 0.0008" material="goal"/>
    <!-- The slippery strip past the grip change, drawn flat under the marks. -->
    <geom name="slippery" type="box" size="0.6 0.1 0.0002" pos="0.9 0 0.0002" material="slippery"/>
    <!-- The TOF wall: both rays point at it along +x. -->
    <geom name="tof_wall" type="box" size="0.01 0.3 0.15" pos="2.0 0 0.15" material="wall"/>
    <camera name="track" mode="trackcom" pos="0.05 -0.55 0.22" xyaxes="1 0 0 0 0.37 1"/>
    <camera name="side" pos="0.3 -1.2 0.3" xyaxes="1 0 0 0 0.25 1"/>
  </worldbody>
</mujoco>
