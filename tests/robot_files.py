"""Robot descriptions the tests share: the shipped file, a coarse four_arm, and a small
two-arm URDF with a shared torso, a continuous, a prismatic and a mimic joint, and a
two-arm MJCF model with every geom type, multi-joint bodies, `<pair>` and `<exclude>`."""

import pathlib

import dlgjk_jax

SHIPPED = pathlib.Path(dlgjk_jax.__file__).parent / "_src" / "robots" / "four_arm.toml"
CHUNK = 512  # states per chunk in dataset tests: 8 chunks on the coarse grid


def coarse_toml() -> str:
    """four_arm with 100 mm lift and 10 degree shoulder steps (11 x 19 x 19 DL-Train)."""
    text = SHIPPED.read_text()
    return text.replace("step = 10.0", "step = 100.0").replace("step = 0.5", "step = 10.0")


TWO_ARMS = """<?xml version="1.0"?>
<robot name="twin">
  <link name="base"><collision><geometry><box size="0.3 0.3 0.1"/></geometry></collision></link>
  <link name="torso"/>
  <link name="l_upper"><collision><origin xyz="0 0 0.15"/>
    <geometry><cylinder radius="0.04" length="0.3"/></geometry></collision></link>
  <link name="l_fore"><collision><origin xyz="0.12 0 0" rpy="0 1.5707963 0"/>
    <geometry><cylinder radius="0.03" length="0.25"/></geometry></collision></link>
  <link name="l_hand"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <link name="r_upper"><collision><origin xyz="0 0 0.15"/>
    <geometry><cylinder radius="0.04" length="0.3"/></geometry></collision></link>
  <link name="r_fore"><collision><origin xyz="0.1 0 0"/>
    <geometry><box size="0.2 0.05 0.05"/></geometry></collision></link>
  <link name="r_finger"><collision><geometry><box size="0.02 0.02 0.06"/></geometry>
    </collision></link>
  <link name="head"><collision><geometry><sphere radius="0.08"/></geometry></collision></link>
  <joint name="waist" type="revolute"><parent link="base"/><child link="torso"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5"/></joint>
  <joint name="head_pan" type="revolute"><parent link="torso"/><child link="head"/>
    <origin xyz="0 0 0.6"/><axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>
  <joint name="l_shoulder" type="revolute"><parent link="torso"/><child link="l_upper"/>
    <origin xyz="0 0.2 0.3" rpy="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2"/></joint>
  <joint name="l_elbow" type="continuous"><parent link="l_upper"/><child link="l_fore"/>
    <origin xyz="0 0 0.3"/><axis xyz="0.6 0 0.8"/></joint>
  <joint name="l_wrist" type="fixed"><parent link="l_fore"/><child link="l_hand"/>
    <origin xyz="0.26 0 0" rpy="0.1 0.2 0.3"/></joint>
  <joint name="r_shoulder" type="revolute"><parent link="torso"/><child link="r_upper"/>
    <origin xyz="0 -0.2 0.3" rpy="0 -0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2"/></joint>
  <joint name="r_slide" type="prismatic"><parent link="r_upper"/><child link="r_fore"/>
    <origin xyz="0 0 0.3"/><axis xyz="1 0 0"/><limit lower="0" upper="0.15"/></joint>
  <joint name="r_grip" type="revolute"><parent link="r_fore"/><child link="r_finger"/>
    <origin xyz="0.22 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3"/>
    <mimic joint="l_shoulder" multiplier="-0.5" offset="0.1"/></joint>
</robot>
"""

SRDF = """<?xml version="1.0"?>
<robot name="twin">
  <disable_collisions link1="l_upper" link2="r_upper" reason="Never"/>
  <disable_collisions link1="l_hand" link2="l_upper" reason="Default"/>
</robot>
"""

ARMS = {"left": "l_*", "right": ["r_upper", "r_fore", "r_finger"]}


MJCF_TWIN = """\
<mujoco model="twin">
  <compiler angle="degree"/>
  <default><geom contype="1" conaffinity="1"/></default>
  <asset>
    <mesh name="wedge" vertex="0 0 0  0.06 0 0  0 0.06 0  0 0 0.06  0.03 0.03 0.05"/>
  </asset>
  <worldbody>
    <geom name="table" type="box" size="0.3 0.3 0.02" pos="0 0 -0.08"/>
    <body name="left_base" pos="0 0.16 0">
      <joint name="left_lift" type="slide" axis="0 0 1" range="-0.05 0.05" ref="0.01"/>
      <geom name="left_post" type="cylinder" size="0.03 0.04"/>
      <body name="left_upper" pos="0 0 0.08" euler="0 0 -30">
        <joint name="left_yaw" axis="0 0 1" range="-120 120" pos="0 0 0.01"/>
        <joint name="left_pitch" axis="0 1 0" range="-60 60" pos="0.01 0 0" ref="10"/>
        <geom name="left_bar" type="capsule" fromto="0 0 0 0.2 0 0" size="0.025"/>
        <body name="left_hand" pos="0.2 0 0" quat="0.9 0.1 0.3 0.2">
          <joint name="left_roll" axis="1 1 0"/>
          <geom type="ellipsoid" size="0.03 0.02 0.05"/>
          <geom type="mesh" mesh="wedge" pos="0.03 0 0"/>
        </body>
      </body>
    </body>
    <body name="right_base" pos="0 -0.16 0">
      <joint name="right_lift" type="slide" axis="0 0 1" range="-0.05 0.05"/>
      <geom name="right_post" type="box" size="0.03 0.03 0.04"/>
      <body name="right_upper" pos="0 0 0.08" euler="0 0 30">
        <joint name="right_yaw" axis="0 0 1" range="-120 120"/>
        <geom name="right_bar" type="capsule" fromto="0 0 0 0.2 0 0" size="0.025"/>
        <body name="right_hand" pos="0.2 0 0">
          <joint name="right_roll" axis="1 0 0" range="-90 90"/>
          <geom name="right_ball" type="sphere" size="0.04"/>
          <geom name="ghost" type="sphere" size="0.05" contype="0" conaffinity="0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="left_hand" body2="right_upper"/>
    <pair geom1="left_bar" geom2="left_post"/>
  </contact>
</mujoco>
"""
MJCF_ARMS = {"left": "left_*", "right": "right_*"}
