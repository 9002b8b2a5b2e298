<!--
  The flying world of gsl-mujoco: the 256 x 128 x 128 m domain of the paper (Sec. V-A) with the
  quadrotor of quadrotor.xml, a floor, sky, light, cameras, the source markers and obstacle slots.

  The domain is [0, 256] x [0, 128] x [0, 128] m (the plume world's frame). gsl_mujoco/scene.py
  loads this file, resizes the floor to PlumeConfig.domain, adds obstacle slots up to
  PlumeConfig.max_obstacles, adds the chase camera to the drone body and moves the markers and
  obstacles every episode (model.geom_pos / geom_size / geom_rgba). Everything here is visual:
  contype = conaffinity = 0. Collisions are detected analytically from the same spheres the wind
  solver and the safety layer get (gsl_mujoco/tasks/gsl.py).

  Names used by the code: geoms "floor", "source", "estimate", "obstacle0".."obstacle7";
  cameras "top", "overview" and (added by scene.py) "chase"; material "obstacle". Geoms carry an
  explicit rgba (it overrides the material's colour), so the code shows/hides them by geom_rgba alpha.
-->
<mujoco model="gsl_scene">
  <include file="quadrotor.xml"/>

  <statistic center="128 64 20" extent="150"/>

  <visual>
    <!-- Offscreen buffer large enough for 1280 x 960 frames; shadows are switched off at render time. -->
    <global offwidth="1280" offheight="960" fovy="45"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.05 0.05 0.05"/>
    <!-- znear, zfar are multiples of the extent (150 m): 0.15 m .. 1500 m. -->
    <map znear="0.001" zfar="10" haze="0.2"/>
    <rgba haze="0.85 0.9 0.95 1"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.65 0.9" rgb2="0.95 0.97 1.0"
             width="256" height="256"/>
    <texture name="ground" type="2d" builtin="checker" rgb1="0.52 0.58 0.46" rgb2="0.47 0.53 0.42"
             mark="edge" markrgb="0.35 0.38 0.32" width="256" height="256"/>
    <!-- 8 m squares on the 256 x 128 m floor. -->
    <material name="ground" texture="ground" texrepeat="32 16" reflectance="0"/>
    <material name="obstacle" rgba="0.62 0.58 0.54 1" specular="0.1"/>
    <material name="source" rgba="0.9 0.1 0.1 1" emission="0.6"/>
    <material name="estimate" rgba="0.1 0.4 1.0 1" emission="0.6"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" pos="128 64 200" dir="-0.3 -0.2 -1" castshadow="false"
           diffuse="0.7 0.7 0.7"/>
    <!-- Land around the domain (visual only, 0.5 m below the domain's floor). -->
    <geom name="land" type="plane" pos="128 64 -0.5" size="768 384 1" rgba="0.45 0.5 0.4 1"
          contype="0" conaffinity="0"/>
    <geom name="floor" type="plane" pos="128 64 0" size="128 64 1" material="ground"
          contype="0" conaffinity="0"/>
    <!-- Straight down over the domain centre; at 240 m a 45 deg (vertical) view spans the 256 m length
         in a 4:3 frame. -->
    <camera name="top" mode="fixed" pos="128 64 240" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="overview" mode="targetbody" target="drone" pos="128 -70 70" fovy="45"/>

    <!-- True source theta (moved every episode and, in Stage 3, every step). -->
    <geom name="source" type="sphere" size="1.5" pos="128 64 0" material="source" rgba="0.9 0.1 0.1 1"
          contype="0" conaffinity="0" group="1"/>
    <!-- Estimated source theta_hat: invisible (alpha 0) until the onboard autonomy sets one. -->
    <geom name="estimate" type="sphere" size="1.5" pos="128 64 -100" material="estimate" rgba="0.1 0.4 1.0 0"
          contype="0" conaffinity="0" group="1"/>

    <!-- Obstacle slots: unused ones sit underground with alpha 0. -->
    <geom name="obstacle0" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
    <geom name="obstacle1" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
    <geom name="obstacle2" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
    <geom name="obstacle3" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
    <geom name="obstacle4" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
    <geom name="obstacle5" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
    <geom name="obstacle6" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
    <geom name="obstacle7" type="sphere" size="1" pos="0 0 -100" material="obstacle" rgba="0.62 0.58 0.54 0" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
