"""Training state on disk without pickle: tensors in safetensors, everything else in JSON.

::

    <out>/state/model.safetensors      the trained weights (network state_dict)
    <out>/state/ema.safetensors        the EMA weights (absent when EMA is off)
    <out>/state/optimizer.safetensors  AdamW moments and step counts: "state.<param index>.<name>"
    <out>/state/state.json             step, epoch, seed, numeric config, optimizer param_groups

Every random draw of a run is a function of (seed, step) (see ``policies.training.objective``),
so step and seed are the RNG state. A directory is written beside its final name and renamed
into place, so an interruption mid-save leaves the previous state intact.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from lag_hw.errors import ConfigurationError

STATE_FORMAT = "lag-hw-train-state/1"


@dataclass(frozen=True)
class TrainState:
    """What a resumed run continues from."""

    step: int
    model: dict[str, torch.Tensor]
    ema: dict[str, torch.Tensor] | None
    optimizer: dict[str, Any]
    numerics: dict[str, Any]
    losses: list[float]


def _tensors(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.detach().contiguous().cpu() for k, v in sd.items()}


def optimizer_to_flat(sd: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """torch optimizer state_dict -> (tensors, JSON part)."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, entry in sd["state"].items():
        for name, value in entry.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{idx}.{name}"] = value.detach().contiguous().cpu()
            else:
                scalars.setdefault(str(idx), {})[name] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def optimizer_from_flat(tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> dict[str, Any]:
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        _, idx, name = key.split(".", 2)
        state.setdefault(int(idx), {})[name] = value
    for idx, entry in meta.get("scalars", {}).items():
        state.setdefault(int(idx), {}).update(entry)
    return {"state": state, "param_groups": meta["param_groups"]}


def replace_dir(tmp: Path, final: Path) -> None:
    """Move a fully written directory ``tmp`` to ``final`` (the old one is removed only afterwards)."""
    old = final.with_name(final.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        os.rename(final, old)
    os.rename(tmp, final)
    if old.exists():
        shutil.rmtree(old)


def save_state(d: Path, state: TrainState) -> Path:
    tmp = d.with_name(d.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    save_file(_tensors(state.model), str(tmp / "model.safetensors"))
    if state.ema is not None:
        save_file(_tensors(state.ema), str(tmp / "ema.safetensors"))
    opt_tensors, opt_meta = optimizer_to_flat(state.optimizer)
    save_file(opt_tensors, str(tmp / "optimizer.safetensors"))
    meta = {"format": STATE_FORMAT, "step": state.step, "numerics": state.numerics, "optimizer": opt_meta,
            "losses": state.losses}
    (tmp / "state.json").write_text(json.dumps(meta) + "\n")
    replace_dir(tmp, d)
    return d


def load_state(d: Path) -> TrainState:
    f = d / "state.json"
    if not f.is_file():
        raise ConfigurationError(f"cannot resume: {f} does not exist (no checkpoint of a previous run in {d.parent})")
    try:
        meta = json.loads(f.read_text())
        if meta.get("format") != STATE_FORMAT:
            raise ConfigurationError(f"{f}: unknown training state format {meta.get('format')!r}; expected {STATE_FORMAT!r}")
        ema = load_file(str(d / "ema.safetensors")) if (d / "ema.safetensors").is_file() else None
        return TrainState(int(meta["step"]), load_file(str(d / "model.safetensors")), ema,
                          optimizer_from_flat(load_file(str(d / "optimizer.safetensors")), meta["optimizer"]),
                          meta["numerics"], [float(x) for x in meta.get("losses", [])])
    except ConfigurationError:
        raise
    except Exception as exc:  # json, safetensors and key errors of a damaged state directory
        raise ConfigurationError(f"cannot resume from {d}: damaged training state ({exc})") from None
