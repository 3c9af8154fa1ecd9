"""The evaluated methods: a row of the paper's Table 1 each, mapped onto a planner.

A method is what ``lag-hw eval --policy NAME`` names. Most are a planner of
:mod:`policies.planners` run on the vision and force checkpoints; ``joint`` (the
paper's Training-Time Noise Fusion baseline) is the ``sync`` planner run on the two
branches of one jointly trained model (see ``policies.training.joint``), so it needs
a joint checkpoint directory.

No torch or MuJoCo import here: the CLI lists the names from this table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from lag_hw.errors import ConfigurationError

if TYPE_CHECKING:
    from policies.planners.config import PlannerConfig


@dataclass(frozen=True)
class Method:
    """One evaluated method.

    planner: the planner it runs; label: its row name in the table; modular: the table's
    "Modular" column (None: not applicable, the vision policy alone); rate_field: the
    PlannerConfig field holding the rate (Hz) the method's output is inferred at.
    """

    name: str
    planner: str
    label: str
    modular: bool | None
    rate_field: str
    needs_joint: bool = False

    def inference_hz(self, config: "PlannerConfig") -> float:
        """The method's output rate (Hz) under ``config`` (the table's "Inference Hz")."""
        if self.rate_field == "force_only_hz":
            return float(config.force_only_hz or config.force_hz)
        return float(getattr(config, self.rate_field))


#: every method, in the order of the paper's Table 1 (the ablations and force_only after it)
METHODS: dict[str, Method] = {m.name: m for m in (
    Method("vision_only", "vision_only", "RISE (vision policy)", None, "vision_hz"),
    Method("joint", "sync", "Training Noise Fusion", False, "sync_hz", needs_joint=True),
    Method("sync", "sync", "Synchronous Composition", True, "sync_hz"),
    Method("lag", "lag", "LAG-Fusion (ours)", True, "force_hz"),
    Method("lag_no_rebase", "lag_no_rebase", "LAG-Fusion w/o rebase", True, "force_hz"),
    Method("lag_const_weights", "lag_const_weights", "LAG-Fusion w/ constant weights", True, "force_hz"),
    Method("force_only", "force_only", "Force policy alone", True, "force_only_hz"),
)}

#: the rows of the table, in order
TABLE_METHODS: tuple[str, ...] = ("vision_only", "joint", "sync", "lag", "lag_no_rebase", "lag_const_weights")


def get_method(name: str) -> Method:
    """The method ``name``; ConfigurationError listing the valid names."""
    if name not in METHODS:
        raise ConfigurationError(f"unknown policy {name!r}; valid choices: {', '.join(METHODS)}")
    return METHODS[name]
