"""Planners of the LAG-Fusion stack: components that turn observations into timestamped waypoints.

Modules, bottom up:
- config: PlannerConfig (rates, latencies, max ages, F/T window, sensor -> TCP transform), PLANNER_NAMES
- history: TimedRing, timestamped ring buffer with interpolated look-ups
- recorder: Observations (Arm, F/T, camera through lag_hw interfaces), ObservationRecorder (1 kHz F/T + pose)
- worker: Worker base (skip accounting, per-query seeding), Plan, PlanLog
- lag: VisionWorker (c_V, T1, t1) and ForceWorker (LAG query at t2, or force_only)
- baselines: SyncWorker, VisionOnlyWorker
- sinks: TrajectorySink (receding-horizon push into the controller's buffer), CollectingSink
- bundle: PolicyBundle from checkpoints or seeded random init, compatibility checks
- registry: planners by name, build_planner, Planner (its components run under either executor)

Use::

    bundle = load_bundle(PolicyBundleConfig(vision_checkpoint=..., force_checkpoint=...))
    cfg = PlannerConfig(name="lag", seed=0)
    sink = TrajectorySink(None, clock, push_chunk=controller.push_chunk)  # receding-horizon chunks
    planner = build_planner(None, cfg, bundle, Observations(arm, ft, camera), sink)
    VirtualTimeExecutor([sim_and_control..., *planner.components], clock).run_until(10.0)
"""

from policies.planners.bundle import PolicyBundle, PolicyBundleConfig, load_bundle
from policies.planners.config import PLANNER_NAMES, FrameTransform, PlannerConfig
from policies.planners.recorder import ObservationRecorder, Observations
from policies.planners.registry import PLANNERS, Planner, build_planner, execution_horizon, list_planners
from policies.planners.sinks import CollectingSink, TrajectorySink
from policies.planners.worker import PlanLog, PlanRecord, WorkerStats

__all__ = [
    "PLANNERS", "PLANNER_NAMES", "CollectingSink", "FrameTransform", "ObservationRecorder", "Observations",
    "PlanLog", "PlanRecord", "Planner", "PlannerConfig", "PolicyBundle", "PolicyBundleConfig", "TrajectorySink",
    "WorkerStats", "build_planner", "execution_horizon", "list_planners", "load_bundle",
]
