<!-- The scene every biped variant is compiled into: floor, physics options, visuals.
     The robot's body tree is added to this spec by mjxbiped/robots.py from a parameter object,
     so every mass/length variant is a properly compiled model (derived inertias included). -->
<mujoco model="mjxbiped">
  <!-- Fast solver settings used for every experiment: Newton with one iteration and few line
       searches is stable only without the implicit Euler damping term (eulerdamp off).
       Checked against C MuJoCo at default settings by bench/solver_check.py. -->
  <option timestep="0.002" iterations="1" ls_iterations="4" integrator="Euler">
    <flag eulerdamp="disable"/>
  </option>
  <compiler angle="radian" autolimits="true"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".3 .4 .5" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>
  <worldbody>
    <light pos="0 -2 3" dir="0 1 -1" directional="true"/>
    <!-- Only the foot spheres collide, and only with the floor (contype/conaffinity). -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1"/>
  </worldbody>
</mujoco>
