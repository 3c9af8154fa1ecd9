"""calibration package of lag-hw: F/T payload + bias identification, gravity compensation, camera files.

Modules (the first four import only lag_hw; the ``mujoco_*``/``sim_*`` ones also
import ``drivers.mujoco`` and are used by ``lag-hw calibrate`` and the tests):
    payload             static payload model, least-squares fit, compensation, PayloadCalibration YAML
    ft_procedure        the generic procedure: move, wait until static, average, fit (any Arm + F/T)
    compensated         CompensatedForceTorque: a F/T sensor reporting the external wrench
    cameras             CameraCalibration files (intrinsics, T_parent_camera) and their loader
    mujoco_ft           simulated positioner, clearance check, pose choice, MJCF ground truth
    sim_ft_calibration  ``lag-hw calibrate ft --backend mujoco``
    mujoco_cameras      ``lag-hw calibrate camera --backend mujoco``

Files of the shipped simulated robot: ``sim_ft_payload.yaml``, ``sim_cameras.yaml``.
"""
