"""Route a simulated wrench over CAN: wrench source -> emulator -> python-can virtual bus -> ati_netcan driver.

``lag-hw run --backend mujoco --ft can`` uses this so the simulated F/T sensor goes
through the same driver, protocol and faults as the real one::

    emulator, channel = start_emulated_sensor(lambda t: mujoco_ft.wrench())
    ft = lag_hw.make_device("ft", "ati_netcan", interface="virtual", channel=channel, base_id=SIM_BASE_ID)
    ...
    ft.close(); emulator.close()
"""

from __future__ import annotations

import uuid

from drivers.can_ft.calibration import default_calibration
from drivers.can_ft.emulator import AtiNetCanEmulator, ResponseHook, WrenchSource

SIM_BASE_ID = 0x20
#: range of the simulated sensor: about +-130 N and +-26 N m at 2.5 mN / 0.5 mN m per count,
#: enough for contact in the sim without saturating the int16 gauges
SIM_RANGE_SCALE = 4.0


def start_emulated_sensor(wrench_source: WrenchSource, *, base_id: int = SIM_BASE_ID,
                          range_scale: float = SIM_RANGE_SCALE,
                          on_reading: ResponseHook | None = None) -> tuple[AtiNetCanEmulator, str]:
    """Start an emulator answering on a fresh virtual channel; returns (emulator, channel).

    ``wrench_source(t) -> (6,)`` [Fx, Fy, Fz, Tx, Ty, Tz] in N and N m, in the sensor
    frame, is called from the emulator's thread once per reading; ``on_reading`` sees
    each reading as it is sent (see :data:`~drivers.can_ft.emulator.ResponseHook`).
    The caller closes the emulator after the driver.
    """
    channel = f"lag-hw-sim-ft-{uuid.uuid4().hex[:12]}"
    emulator = AtiNetCanEmulator(channel, base_id=base_id, wrench=wrench_source,
                                 calibrations={0: default_calibration(range_scale=range_scale)},
                                 on_reading=on_reading)
    return emulator, channel
