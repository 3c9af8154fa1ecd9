"""A planner in its own process above the 1 kHz loop, on the MuJoCo backend (``lag-hw run --policy NAME``).

Process model::

    this process (the loop's)                        planner process (spawned)
    MuJoCo arm + F/T (lockstep), ImpedanceController  RemoteArm, RemoteForceTorque, MirrorCamera
    ControlLoop thread, 1 kHz                         ObservationRecorder + workers (WallClockExecutor)
      LoopBridge: waypoints in, arm state out  <-->   TrajectorySink -> RingPush -> waypoint ring
      SensorPublisher: every F/T sample, sim qpos --> F/T ring drained by the recorder, mirror posed+rendered

Only names and config JSON cross the process boundary (:class:`~policies.planners.process_main.PlannerProcessSpec`);
data goes through shared memory; the camera is rendered in the planner process, so neither
inference nor rendering can take the loop's GIL.

:func:`run_with_planner` runs one episode and returns its summary
(:class:`~policies.planners.process_report.PlannerRunSummary`, as a JSON-ready dict);
:class:`PlannerRun` is the same in steps (start, wait, close), e.g. to inject a fault while
it runs. An optional :class:`SceneEpisode` (e.g. a task, :mod:`policies.planners.task_run`)
sets up the simulation before the loop starts, may end the run early, and reads the
simulation after the loop stopped, all in this process. With random weights (no
checkpoint) the policy output is physically meaningless: the controller's safety layer
(workspace box, speed limit) keeps the arm safe, which is what such a run shows. If the
planner process dies, the loop keeps running, the watchdog holds and then stops the arm,
and :class:`PlannerProcessError` reports the exit code.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import time
import uuid
from pathlib import Path
from typing import Protocol

import numpy as np

from lag_hw.config import SystemConfig
from lag_hw.errors import ConfigurationError
from policies.checkpoint import CONFIG as CHECKPOINT_CONFIG
from policies.checkpoint import recorded_camera
from policies.planners.bundle import PolicyBundleConfig
from policies.planners.config import PLANNER_NAMES, PlannerConfig
from policies.planners.process_report import ModeChange, PlannerProcessError, PlannerRunSummary, exit_text

FT_SOURCES = ("sim", "can")
#: s the loop keeps running after the watchdog stopped the arm, once the planner died
STOP_OBSERVE_S = 0.3
#: s between two looks at the planner process and the controller's mode (this thread shares the loop's GIL)
POLL_S = 0.01


class SceneEpisode(Protocol):
    """What a run does with the simulation in the loop's process (the planner process only sees sensors)."""

    def setup(self, sim) -> None:
        """After the devices connected, before the planner process and the loop start (e.g. place objects)."""

    def finished(self) -> bool:
        """Polled (about every ``POLL_S``) while the loop runs; True ends the run early."""

    def finish(self, sim) -> None:
        """After the loop stopped, before the devices close (final metrics); also on failures. Idempotent."""


class PlannerRun:
    """One episode: the loop and devices here, the planner in a spawned process. Use as a context manager.

    ``start()`` connects the devices, spawns the planner process, waits until it is built,
    then starts the 1 kHz loop; ``wait()`` runs to the planner's end and returns the
    summary (raises :class:`PlannerProcessError` if the planner failed or died);
    ``close()`` (also on exceptions) kills a live child, stops the loop, unlinks the
    shared memory and closes the devices.
    """

    def __init__(self, system_config: SystemConfig, planner_name: str, seconds: float, seed: int = 0,
                 vision_checkpoint: Path | None = None, force_checkpoint: Path | None = None, ft_source: str = "sim",
                 video: Path | None = None, *, planner_config: PlannerConfig | None = None, bundle_config: PolicyBundleConfig | None = None,
                 controller_config=None, startup_timeout: float = 180.0, episode: SceneEpisode | None = None) -> None:
        if planner_name not in PLANNER_NAMES:
            raise ConfigurationError.unknown_name("planner", planner_name, PLANNER_NAMES)
        if ft_source not in FT_SOURCES:
            raise ConfigurationError.unknown_name("F/T source", ft_source, FT_SOURCES)
        if not (seconds > 0 and math.isfinite(seconds)):
            raise ConfigurationError(f"seconds must be a finite number > 0, got {seconds}")
        for what, p in (("vision_checkpoint", vision_checkpoint), ("force_checkpoint", force_checkpoint)):
            if p is not None and not (Path(p) / CHECKPOINT_CONFIG).is_file():
                raise ConfigurationError(f"{what} {str(p)!r} is not a checkpoint directory (no {CHECKPOINT_CONFIG}; "
                                         f"a checkpoint is the policy/ directory that lag-hw train writes)")
        self.system_config, self.planner_name, self.seconds, self.seed = system_config, planner_name, float(seconds), seed
        self.ft_source, self.startup_timeout = ft_source, startup_timeout
        if video is not None:
            from drivers.mujoco.video import check_video_path

            video = check_video_path(Path(video))
        self.video_path = video
        self._states = None  # drivers.mujoco.video.StateRecorder while recording
        self.planner_config = (planner_config or PlannerConfig()).model_copy(update={"name": planner_name, "seed": seed})
        bundle = bundle_config or PolicyBundleConfig()
        update: dict[str, object] = {"init_seed": seed}
        if vision_checkpoint is not None:
            update["vision_checkpoint"] = Path(vision_checkpoint)
        if force_checkpoint is not None:
            update["force_checkpoint"] = Path(force_checkpoint)
        self.bundle_config = bundle.model_copy(update=update)
        self.controller_config = controller_config
        self.episode = episode
        self._stop_event = None  # multiprocessing Event: set to end the planner's run early
        self.prefix = f"lagpl_{os.getpid()}_{uuid.uuid4().hex[:8]}"
        self.robot = self.loop = self.controller = None
        self.control = self.sensors = self.publisher = None
        self.process: mp.process.BaseProcess | None = None
        self._conn = None
        self._can: tuple | None = None  # (emulator, driver) with ft_source="can"
        self._modes: list[ModeChange] = []
        self._t_loop0 = 0.0
        self._planner_report: dict = {}
        self._closed = False

    # ------------------------------------------------------------------ setup
    def _connect_devices(self) -> tuple:
        from drivers.mujoco.arm import MujocoArm
        from lag_hw.runtime import Robot

        robot = Robot.from_config(self.system_config.robot)
        self.robot = robot
        arm = robot.arm
        if not isinstance(arm, MujocoArm) or not arm.config.step_on_command:
            raise ConfigurationError("a planner run drives the MuJoCo backend in lockstep: the arm driver must be "
                                     "'mujoco' with step_on_command: true")
        arm.connect()
        sim_ft = robot.ft
        if sim_ft is not None:
            sim_ft.connect()
        loop_ft = sim_ft
        if self.ft_source == "can":
            if sim_ft is None:
                raise ConfigurationError("ft_source 'can' routes the simulated F/T sensor over CAN; "
                                         "the robot config has no F/T sensor")
            from drivers.can_ft.sim_bridge import SIM_BASE_ID, start_emulated_sensor
            from lag_hw.registry import make_device

            emulator, channel = start_emulated_sensor(lambda t: sim_ft.read_latest(math.inf).wrench)
            can_ft = make_device("ft", "ati_netcan", interface="virtual", channel=channel, base_id=SIM_BASE_ID,
                                 frame=sim_ft.frame)
            self._can = (emulator, can_ft)
            can_ft.connect()
            loop_ft = can_ft
        return arm, loop_ft

    def _camera_config(self, sim):
        spec = self.system_config.robot.camera
        if spec is None:
            return None
        if spec.driver != "mujoco":
            raise ConfigurationError(f"a planner run renders the camera from a mirror of the simulation: camera "
                                     f"driver must be 'mujoco', got {spec.driver!r}")
        cfg = self.system_config.robot.driver_config("camera")
        vision = self.bundle_config.vision_checkpoint
        if vision is not None:
            from policies.planners.bundle import check_trained_camera

            check_trained_camera(recorded_camera(vision), cfg.camera, cfg.width, cfg.height,
                                 "set robot.camera.options camera / width / height to those (or leave them unset "
                                 "in the config: a planner run then uses the checkpoint's)")
        return cfg.model_copy(update={"sim": f"{self.prefix}_mirror", "model": sim.settings.model,
                                      "physics_dt": None, "control_dt": None})

    def start(self) -> None:
        from controllers.config import controller_config_for
        from controllers.controller import ImpedanceController
        from controllers.ipc import ControlChannels, LoopBridge
        from controllers.ipc_sensors import BridgeChain, SensorChannels, SensorLayout, SensorPublisher
        from controllers.loop import ControlLoop
        from controllers.model import RobotModel
        from policies.planners import process_main

        try:
            arm, ft = self._connect_devices()
            d, sim = arm.description, arm.sim
            if self.episode is not None:
                self.episode.setup(sim)
            model = RobotModel(Path(d.model_path), d.joint_names, d.tcp_frame, d.ft_frame)
            self.controller = ImpedanceController(model, d, controller_config_for(arm, self.controller_config), expects_ft=ft is not None)
            self.loop = ControlLoop(arm, self.controller, ft=ft)
            layout = SensorLayout(int(sim.model.nq), int(sim.model.nmocap), ngeom=int(sim.model.ngeom))
            self.control = ControlChannels.create(self.prefix, d.dof)
            self.sensors = SensorChannels.create(self.prefix, layout)
            self.publisher = SensorPublisher(self.sensors, ft, sim)
            self.loop.bridge = BridgeChain(LoopBridge(self.control), self.publisher)
            if self.video_path is not None:
                from drivers.mujoco.video import StateRecorder

                self._states = StateRecorder(sim, fps=20.0)
                self._states.__enter__()
            spec = process_main.PlannerProcessSpec(
                prefix=self.prefix, nq=layout.nq, nmocap=layout.nmocap, ngeom=layout.ngeom,
                ft_capacity=layout.ft_capacity, arm=process_main.ArmDescriptionSpec.of(d),
                ft_frame=None if ft is None else ft.frame, camera=self._camera_config(sim),
                planner=self.planner_config, bundle=self.bundle_config, seconds=self.seconds)
            ctx = mp.get_context("spawn")
            parent_conn, child_conn = ctx.Pipe(duplex=False)
            self._conn = parent_conn
            self._stop_event = ctx.Event()
            self.process = ctx.Process(target=process_main.main,
                                       args=(spec.model_dump_json(), child_conn, self._stop_event),
                                       name=f"lag-hw:planner:{self.planner_name}", daemon=True)
            self.process.start()
            child_conn.close()
            self._expect("ready", self.startup_timeout)
            self.loop.start()
            self._t_loop0 = time.monotonic()
            self._modes.append(ModeChange(0.0, self.controller.mode.value))
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ running
    def _note_mode(self) -> None:
        m = self.controller.mode.value
        if not self._modes or self._modes[-1].mode != m:
            self._modes.append(ModeChange(time.monotonic() - self._t_loop0, m))

    def _receive(self, timeout: float = 0.0) -> dict | None:
        """The next message, waiting up to ``timeout`` s (blocked in the kernel, not holding the GIL)."""
        if self._conn is None:
            time.sleep(timeout)
            return None
        if not self._conn.poll(timeout):
            return None
        try:
            return json.loads(self._conn.recv_bytes().decode())
        except (EOFError, OSError):
            self._conn = None
            return None

    def _expect(self, kind: str, timeout: float) -> dict:
        """Wait for message ``kind`` from the planner, watching the loop's mode; raise if it fails or dies."""
        deadline = time.monotonic() + timeout
        while True:
            msg = self._receive(POLL_S)
            if msg is not None:
                if msg["kind"] == kind:
                    return msg
                if msg["kind"] == "error":
                    self._child_failed(msg)
            elif not self.process.is_alive():
                msg = self._receive()  # a message sent just before exiting
                if msg is not None and msg["kind"] == kind:
                    return msg
                if msg is not None and msg["kind"] == "error":
                    self._child_failed(msg)
                self._child_died()
            if time.monotonic() > deadline:
                raise PlannerProcessError(f"the planner process sent no {kind!r} within {timeout:.0f} s; killed it",
                                          exit_code=None, summary=self.summary() if self.loop else None)
            if self.loop is not None and self.loop.running:
                self._note_mode()
                if self.episode is not None and not self._stop_event.is_set() and self.episode.finished():
                    self._stop_event.set()  # the planner ends its run and sends its summary

    def _child_failed(self, msg: dict) -> None:
        self.process.join(5.0)
        text = f"planner process failed ({exit_text(self.process.exitcode)}): {msg['type']}: {msg['message']}"
        if msg["type"] == "ConfigurationError":
            raise ConfigurationError(text)
        raise PlannerProcessError(text, exit_code=self.process.exitcode, traceback=msg.get("traceback"),
                                  summary=self._after_death() if self.loop is not None and self.loop.running else None)

    def _child_died(self) -> None:
        code = self.process.exitcode
        when = (f"{time.monotonic() - self._t_loop0:.2f} s into the run" if self._t_loop0
                else "before it was ready (the loop never started)")
        summary = self._after_death() if self.loop is not None and self.loop.running else None
        what = ""
        if summary is not None:
            a = summary.after_planner_exit
            what = (f"; the loop kept running ({a['cycles']} cycles since), the controller went "
                    f"{' -> '.join(a['modes_seen'])}")
            if a["drift_after_stop_m"] is not None:
                what += f", TCP drift {a['drift_after_stop_m'] * 1e3:.2f} mm in the {STOP_OBSERVE_S:.1f} s after the stop"
        raise PlannerProcessError(f"planner process {self.planner_name!r} died ({exit_text(code)}) {when}{what}",
                                  exit_code=code, summary=summary)

    def _tcp_position(self) -> np.ndarray | None:
        s = self.control.read_state()
        return None if s is None else s.T_base_tcp[:3, 3].copy()

    def _after_death(self) -> "PlannerRunSummary":
        """Keep the loop running until the watchdog stopped the arm (bounded), then summarise.

        ``moved_in_hold_m``: TCP displacement from the first tick out of TRACK to the stop (the
        arm settles on the last target); ``drift_after_stop_m``: displacement during the
        ``STOP_OBSERVE_S`` after the stop began (the damped stop holds still).
        """
        cycles0, since = self.loop.cycles, len(self._modes) - 1
        deadline = time.monotonic() + self.controller.config.safety.watchdog_stop_after + 1.0
        p_hold = p_stop = None
        while time.monotonic() < deadline:
            self._note_mode()
            mode = self.controller.mode.value
            if p_hold is None and mode != "track":
                p_hold = self._tcp_position()
            if mode in ("stop", "fault"):
                p_stop = self._tcp_position()
                break
            time.sleep(POLL_S)
        time.sleep(STOP_OBSERVE_S)
        self._note_mode()
        p_end = self._tcp_position()

        def dist(a, b) -> float | None:
            return None if a is None or b is None else round(float(np.linalg.norm(b - a)), 6)

        summary = self.summary()
        summary.after_planner_exit = {"cycles": self.loop.cycles - cycles0, "moved_in_hold_m": dist(p_hold, p_stop),
                                      "drift_after_stop_m": dist(p_stop, p_end),
                                      "modes_seen": [m.mode for m in self._modes[since:]]}
        return summary

    @property
    def planner_pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    @property
    def waypoints_received(self) -> int:
        """Waypoints the controller's buffer has seen (accepted or dropped) plus those the bridge rejected."""
        if self.controller is None or self.controller.buffer is None:
            return 0
        st = self.controller.buffer.stats
        bridge = self.loop.bridge.bridges[0] if self.loop is not None else None
        return (st.accepted + st.dropped_past + st.dropped_out_of_order + st.rejected_invalid
                + (bridge.rejected if bridge is not None else 0))

    def wait(self) -> PlannerRunSummary:
        """Run until the planner reports (``seconds`` plus its start-up); the summary, or PlannerProcessError."""
        try:
            try:
                msg = self._expect("summary", self.seconds + 60.0)
            except PlannerProcessError as exc:
                if exc.summary is not None:
                    self.loop.stop()
                    exc.summary.video = self._write_video()
                raise
            self._planner_report = {k: v for k, v in msg.items() if k != "kind"}
            self._note_mode()
            self.loop.stop()  # the planner is done: end the episode here, not after its interpreter exits
            self._finish_episode()
            self.process.join(10.0)
            summary = self.summary()
            summary.video = self._write_video()
            return summary
        finally:
            self.close()

    def _finish_episode(self) -> None:
        if self.episode is not None and self.robot is not None and self.robot.arm.is_connected:
            self.episode.finish(self.robot.arm.sim)

    def _write_video(self) -> dict | None:
        """Render the recorded states (after the loop stopped: no GL work while it ran)."""
        if self._states is None:
            return None
        from drivers.mujoco.video import write_video

        rec, self._states = self._states, None
        rec.__exit__()
        cfg = self._camera_config(rec.sim)
        camera = "scene_camera" if cfg is None else cfg.camera
        frames = write_video(rec.sim, rec.states, self.video_path, camera=camera)
        return {"path": str(self.video_path), "frames": frames, "camera": camera}

    # ------------------------------------------------------------------ results and teardown
    def summary(self) -> PlannerRunSummary:
        ctl, loop = self.controller, self.loop
        st = ctl.buffer.stats if ctl.buffer is not None else None
        bridge = loop.bridge.bridges[0]
        waypoints = {"received": self.waypoints_received, "accepted": st.accepted if st else 0,
                     "dropped_past": st.dropped_past if st else 0,
                     "dropped_out_of_order": st.dropped_out_of_order if st else 0,
                     "rejected_invalid": st.rejected_invalid if st else 0, "rejected_by_bridge": bridge.rejected,
                     "lost_in_ring": self.control.waypoints.lost if self.control is not None else 0}
        f = ctl.latch.fault
        ft = {"source": self.ft_source, **self.publisher.summary(),
              "ring_lost_in_planner": self._planner_report.get("ft_ring_lost")}
        return PlannerRunSummary(
            planner_name=self.planner_name, ft_source=self.ft_source, seconds=self.seconds,
            wall_s=time.monotonic() - self._t_loop0 if self._t_loop0 else 0.0, loop=loop.stats().as_dict(),
            final_mode=ctl.mode.value, fault=None if f is None else f"{f.kind}: {f.message}",
            watchdog_stops=ctl.stats.watchdog_stops, modes=list(self._modes), waypoints=waypoints, ft=ft,
            planner=dict(self._planner_report),
            planner_exit_code=None if self.process is None else self.process.exitcode)

    def close(self) -> None:
        """Kill a live planner process, stop the loop, unlink the shared memory, close the devices. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._states is not None:
                self._states.__exit__()
                self._states = None
            if self.process is not None and self.process.is_alive():
                self.process.kill()
                self.process.join(5.0)
        finally:
            try:
                if self.loop is not None:
                    self.loop.stop()
                self._finish_episode()
            finally:
                if self.publisher is not None:
                    self.publisher.detach()
                for ch in (self.sensors, self.control):
                    if ch is not None:
                        ch.close()
                if self._conn is not None:
                    self._conn.close()
                if self._can is not None:
                    emulator, can_ft = self._can
                    can_ft.close()
                    emulator.close()
                if self.robot is not None:
                    self.robot.close()

    def __enter__(self) -> "PlannerRun":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def with_trained_camera(system_config: SystemConfig, vision_checkpoint: Path | None) -> SystemConfig:
    """``system_config`` with the MuJoCo camera options the config leaves unset (``camera``, ``width``,
    ``height``) taken from the camera the vision checkpoint was trained on; options the config sets are
    kept (:class:`PlannerRun` refuses them if they differ)."""
    robot = system_config.robot
    spec = robot.camera
    trained = recorded_camera(vision_checkpoint)
    if spec is None or spec.driver != "mujoco" or trained is None:
        return system_config
    recorded = {"camera": trained.name, "width": trained.width, "height": trained.height}
    camera = {"driver": spec.driver, "options": {**recorded, **spec.options}}
    try:
        new_robot = type(robot).model_validate({**robot.model_dump(), "camera": camera})
    except ValueError as exc:
        raise ConfigurationError(f"the vision checkpoint's camera does not fit the robot config: {exc}") from None
    return system_config.model_copy(update={"robot": new_robot})


def run_with_planner(system_config: SystemConfig, planner_name: str, seconds: float, seed: int = 0,
                     vision_checkpoint: Path | None = None, force_checkpoint: Path | None = None,
                     ft_source: str = "sim", video: Path | None = None, *,
                     planner_config: PlannerConfig | None = None, bundle_config: PolicyBundleConfig | None = None,
                     controller_config=None) -> dict:
    """Run planner ``planner_name`` in its own process above the 1 kHz loop for ``seconds`` of wall time.

    The MuJoCo robot of ``system_config`` runs here in lockstep under the impedance
    controller; the planner (random weights seeded by ``seed`` unless checkpoints are
    given) runs in a spawned process on shared memory. ``ft_source``: 'sim' (the
    simulated sensor) or 'can' (the same wrench through the ATI Net CAN emulator and
    driver on a virtual bus, in this process). The camera renders what the vision checkpoint
    was trained on, unless the config sets its options (:func:`with_trained_camera`).
    ``video``: an .mp4 rendered after the run from states recorded at 20 Hz. Returns
    :meth:`PlannerRunSummary.as_dict` (JSON-ready); raises ConfigurationError for bad
    names/configs and PlannerProcessError (``exit_code``, ``summary``) when the planner
    process fails or dies.
    """
    if vision_checkpoint is None and bundle_config is not None:
        vision_checkpoint = bundle_config.vision_checkpoint
    system_config = with_trained_camera(system_config, vision_checkpoint)
    with PlannerRun(system_config, planner_name, seconds, seed, vision_checkpoint, force_checkpoint, ft_source,
                    video, planner_config=planner_config, bundle_config=bundle_config,
                    controller_config=controller_config) as run:
        run.start()
        return run.wait().as_dict()
