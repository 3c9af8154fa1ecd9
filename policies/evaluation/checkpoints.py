"""Where evaluation finds trained policies by default: the repository's ``checkpoints/`` folder.

Layout (per task, then shared as a fallback)::

    checkpoints/<task>/vision/   checkpoints/<task>/force/   checkpoints/<task>/joint/
    checkpoints/vision/          checkpoints/force/          checkpoints/joint/

``vision`` and ``force`` are policy checkpoint directories (``policies.checkpoint``),
``joint`` a joint-model directory (``policies.training.joint``: vision/, force/, joint.json).
Anything absent is None: the evaluation then runs seeded random weights and says so loudly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: the repository's shipped checkpoints (exists only when the training engineer added it)
CHECKPOINTS_DIR = Path(__file__).resolve().parents[2] / "checkpoints"


@dataclass(frozen=True)
class CheckpointSet:
    """Checkpoint directories of one task (None: not available)."""

    vision: Path | None = None
    force: Path | None = None
    joint: Path | None = None

    @property
    def untrained(self) -> list[str]:
        """The policies that would run with random weights."""
        return [k for k in ("vision", "force") if getattr(self, k) is None]


def default_checkpoints(task: str, root: Path = CHECKPOINTS_DIR) -> CheckpointSet:
    """The checkpoints found for ``task`` under ``root`` (see the module docstring)."""
    found: dict[str, Path | None] = {}
    for kind in ("vision", "force", "joint"):
        found[kind] = next((p for p in (root / task / kind, root / kind) if p.is_dir()), None)
    return CheckpointSet(**found)


def with_overrides(base: CheckpointSet, vision: Path | None = None, force: Path | None = None,
                   joint: Path | None = None) -> CheckpointSet:
    """``base`` with every given path replacing its entry."""
    return CheckpointSet(vision if vision is not None else base.vision, force if force is not None else base.force,
                         joint if joint is not None else base.joint)
