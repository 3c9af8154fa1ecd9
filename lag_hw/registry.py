"""Driver registry: names -> ``"module:Class"`` strings, imported only when used.

Built-in drivers are listed in :data:`BUILTIN_DRIVERS`. Installed packages add more
through the entry-point group ``lag_hw.drivers``; each entry is named
``"<kind>.<driver>"`` (kind in arm, ft, camera), e.g. in the plug-in's pyproject::

    [project.entry-points."lag_hw.drivers"]
    "ft.my_sensor" = "my_pkg.sensor:MySensor"
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Any

from pydantic import ValidationError

from lag_hw.clock import Clock
from lag_hw.errors import ConfigurationError
from lag_hw.interfaces import DEVICE_KINDS, Device

ENTRY_POINT_GROUP = "lag_hw.drivers"

BUILTIN_DRIVERS: dict[str, dict[str, str]] = {
    "arm": {"mujoco": "drivers.mujoco.arm:MujocoArm"},
    "ft": {
        "mujoco": "drivers.mujoco.ft:MujocoForceTorque",
        "ati_netcan": "drivers.can_ft.driver:AtiNetCanSensor",
    },
    "camera": {"mujoco": "drivers.mujoco.camera:MujocoCamera"},
}


def _check_kind(kind: str) -> None:
    if kind not in DEVICE_KINDS:
        raise ConfigurationError.unknown_name("device kind", kind, DEVICE_KINDS)


def _plugin_drivers() -> dict[str, dict[str, str]]:
    found: dict[str, dict[str, str]] = {k: {} for k in DEVICE_KINDS}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        kind, _, name = ep.name.partition(".")
        if kind in found and name:
            found[kind][name] = ep.value
    return found


def driver_table() -> dict[str, dict[str, str]]:
    """All drivers per kind: built-ins first, then plug-ins (a plug-in cannot shadow a built-in)."""
    table = {k: dict(v) for k, v in BUILTIN_DRIVERS.items()}
    for kind, entries in _plugin_drivers().items():
        for name, target in entries.items():
            table[kind].setdefault(name, target)
    return table


def list_drivers() -> dict[str, list[str]]:
    """Registered driver names per device kind, e.g. ``{"arm": ["mujoco"], ...}``."""
    return {kind: sorted(names) for kind, names in driver_table().items()}


def load_driver(kind: str, driver: str) -> type[Device]:
    """Import and return the driver class registered as ``driver`` for ``kind``."""
    _check_kind(kind)
    names = driver_table()[kind]
    if driver not in names:
        raise ConfigurationError.unknown_name(f"{kind} driver", driver, names)
    target = names[driver]
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
        cls = getattr(module, attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigurationError(f"{kind} driver {driver!r} ({target}) cannot be loaded: {exc}") from exc
    if not (isinstance(cls, type) and issubclass(cls, Device) and cls.kind == kind):
        raise ConfigurationError(f"{kind} driver {driver!r} ({target}) is not a lag_hw {kind} device class")
    return cls


def format_validation_error(prefix: str, exc: ValidationError) -> str:
    """One line per problem, each with its field path: ``prefix.field: message``."""
    lines = []
    for err in exc.errors():
        path = ".".join(str(p) for p in (prefix, *err["loc"]) if p != "")
        msg = err["msg"].removeprefix("Value error, ")
        lines.append(f"{path}: {msg}" if path else msg)
    return "; ".join(lines)


def validate_options(kind: str, driver: str, options: dict[str, Any]):
    """Validate ``options`` through the driver's config model; errors name the field path."""
    cls = load_driver(kind, driver)
    try:
        return cls.config_model.model_validate(options)
    except ValidationError as exc:
        raise ConfigurationError(f"invalid options for {kind} driver {driver!r}: "
                                 + format_validation_error(kind, exc)) from None


def make_device(kind: str, driver: str, clock: Clock | None = None, **options: Any) -> Device:
    """Create an *unconnected* device: ``make_device("ft", "ati_netcan", channel="can0")``."""
    cls = load_driver(kind, driver)
    config = validate_options(kind, driver, options)
    return cls(config, clock=clock)
