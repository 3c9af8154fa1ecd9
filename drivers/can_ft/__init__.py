"""ATI Net CAN OEM six-axis F/T sensor over CAN: protocol codec, driver and device emulator.

- :mod:`drivers.can_ft.protocol`: pure encode/decode of every request and response (no I/O).
- :mod:`drivers.can_ft.units`: the device's force/torque unit codes and their SI factors.
- :mod:`drivers.can_ft.driver`: :class:`AtiNetCanSensor`, registered as ft driver ``"ati_netcan"``.
- :mod:`drivers.can_ft.emulator`: :class:`AtiNetCanEmulator`, the device on any python-can bus, with faults.
- :mod:`drivers.can_ft.sim_bridge`: route a simulated wrench through emulator -> virtual bus -> driver.

Nothing here is imported by ``import lag_hw``; python-can loads when the driver or emulator does.
"""
