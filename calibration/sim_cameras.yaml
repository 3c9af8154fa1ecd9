# Camera calibration written by lag-hw (calibration/cameras.py).
# T_parent_camera: optical convention (x right, y down, z forward); parent 'base' = robot base.
source: MuJoCo scene drivers/mujoco/assets/scene.xml via the MujocoCamera driver (lag-hw
  calibrate camera --backend mujoco)
cameras:
- name: scene_camera
  width: 320
  height: 240
  fx: 216.48573063257084
  fy: 216.48573063257084
  cx: 159.5
  cy: 119.5
  parent: base
  T_parent_camera:
  - [-0.7071067811865475, 0.31367750046375453, -0.633724250524478, 1.3]
  - [0.7071067811865476, 0.3136775004637544, -0.633724250524478, 1.0]
  - [-5.551115123125783e-17, -0.8962214298964417, -0.44360697536713434, 1.0]
  - [0.0, 0.0, 0.0, 1.0]
- name: wrist_camera
  width: 320
  height: 240
  fx: 171.37776080905377
  fy: 171.37776080905377
  cx: 159.5
  cy: 119.5
  parent: link7
  T_parent_camera:
  - [1.0000000000000027, 2.0872680585186762e-17, 2.4651931484561114e-32, 0.06500000000000017]
  - [2.0872680585186762e-17, 1.0000000000000029, -2.4651875091747794e-32, -2.7755575615628914e-17]
  - [2.4651931484561114e-32, -2.4651875091747794e-32, 1.000000000000003, 0.11700000000000033]
  - [0.0, 0.0, 0.0, 1.0]
