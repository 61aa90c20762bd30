"""Run configuration: TOML files plus ``key.sub=value`` overrides, into config dataclasses.

A run is described by one TOML file (``configs/tiny.toml``, ``small.toml``, ``paper.toml``)::

    [model]           [model.encoder]   [model.decoder]      # seamcrafter.model.ModelConfig
    [data]                                                   # DataConfig below
    [train]                                                  # TrainConfig below
    [dpo]                                                    # DPOConfig below (seamcraft dpo)

Every key is optional (the dataclass defaults fill in), every key given must exist: a misspelt key
is an error, not silently ignored. Command-line overrides use dotted paths and TOML values::

    seamcraft pretrain --config configs/tiny.toml ... train.lr=1e-3 data.augment=false \\
        model.decoder.n_layer=4 train.betas=[0.9,0.95]

A value that is not valid TOML is taken as a string (``train.device=cpu``). The resolved config
(:meth:`RunConfig.to_dict`) is what a checkpoint's ``config.json`` holds, so a checkpoint
rebuilds its model with nothing else.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field
from typing import Any

from .errors import SeamcraftError
from .io_util import read_text


class ConfigError(SeamcraftError):
    """A config file or override is malformed, names an unknown key, or has a value of the wrong type."""


class CheckpointError(SeamcraftError):
    """A checkpoint folder is missing, incomplete or unreadable."""


@dataclass
class DataConfig:
    """What the data loader feeds the model (seamcrafter.data)."""

    geometry_points: int = 4096  # N_g: area-uniform surface samples (paper: 30,720)
    topology_points: int = 4096  # N_t: vertex/edge skeleton samples (paper: 30,720)
    augment: bool = True  # the paper's rotation/scale/translation, fresh every epoch
    rotation_step_deg: float = 10.0
    scale_min: float = 0.9
    scale_max: float = 1.1
    translate: float = 0.1
    # sequences longer than the model's max_len: "random" = a random window of whole segments
    # (loss on the window's first segment masked unless it starts at BOS), "prefix" = the first
    # whole segments that fit; the paper trains on full sequences (its max_len is large enough)
    crop: str = "random"
    num_workers: int = 0  # DataLoader workers (0: load in the training process)


@dataclass
class TrainConfig:
    """Optimisation and bookkeeping (seamcrafter.train)."""

    seed: int = 0
    batch_size: int = 8  # sequences per micro-batch per process
    grad_accum: int = 1  # micro-batches per optimiser step
    max_steps: int = 1000  # optimiser steps (the cosine schedule ends here)
    lr: float = 3e-4
    min_lr: float = 3e-5
    warmup_steps: int = 100
    weight_decay: float = 0.1  # on matrices only: not on norms, biases, embeddings
    beta1: float = 0.9
    beta2: float = 0.95
    grad_clip: float = 1.0  # max global gradient norm (0: off)
    dtype: str = "auto"  # "auto" (bf16 autocast on CUDA, fp32 on CPU), "bf16", "fp32"
    device: str = "auto"  # "auto", "cpu", "cuda"
    threads: int = 0  # torch CPU threads per process (0: torch's default; 1 is fastest on a busy CPU)
    log_interval: int = 10  # steps between metrics.jsonl lines
    eval_interval: int = 100  # steps between validation losses (0: only at the end)
    eval_batches: int = 8  # micro-batches of the val split per validation (0: all of it)
    ckpt_interval: int = 500  # steps between checkpoints (and always at the end)
    keep_checkpoints: int = 3  # newest checkpoints kept (0: all)
    # the softmax renormalised over the coordinates a mesh vertex allows given the endpoint's
    # earlier ones (seamcrafter.vertex_constraint); validation reports both losses either way
    vertex_softmax: bool = False


@dataclass
class DPOConfig:
    """Preference post-training (seamcrafter.dpo; ``seamcraft dpo``). The paper: 4,000 pairs,
    2,500 steps at a fixed learning rate of 1e-6 (configs/paper.toml)."""

    beta: float = 0.1  # scale of the log-ratio margin in the DPO loss
    lr: float = 1e-6  # fixed after warmup
    warmup_steps: int = 0
    max_steps: int = 2500
    batch_pairs: int = 4  # pairs per micro-batch per process (each pair: its chosen and rejected sequence)
    grad_accum: int = 1
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    log_interval: int = 10
    ckpt_interval: int = 500
    keep_checkpoints: int = 3


def _model_config_cls():
    from .model import ModelConfig  # the model worker's module; imported lazily

    return ModelConfig


@dataclass
class RunConfig:
    """Everything a training run needs: model + data + train, and dpo for post-training."""

    model: Any = None  # seamcrafter.model.ModelConfig
    data: DataConfig = field(default_factory=DataConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    dpo: DPOConfig = field(default_factory=DPOConfig)

    def __post_init__(self):
        if self.model is None:
            self.model = _model_config_cls()()

    def to_dict(self) -> dict:
        return {"model": self.model.to_dict(), "data": dataclasses.asdict(self.data),
                "train": dataclasses.asdict(self.train), "dpo": dataclasses.asdict(self.dpo)}

    @classmethod
    def from_dict(cls, d: dict, source=None) -> RunConfig:
        """Build from nested dicts, checking every key and value type against the defaults."""
        d = dict(d or {})
        unknown = set(d) - {"model", "data", "train", "dpo"}
        if unknown:
            raise ConfigError(source, f"unknown section [{sorted(unknown)[0]}] (known: model, data, train, dpo)")
        ModelConfig = _model_config_cls()
        model_defaults = ModelConfig().to_dict()
        model_d = _merge(model_defaults, d.get("model") or {}, "model", source)
        try:
            model = ModelConfig.from_dict(model_d)
        except (TypeError, ValueError, KeyError) as exc:
            raise ConfigError(source, f"[model]: {exc}") from None
        data = DataConfig(**_merge(dataclasses.asdict(DataConfig()), d.get("data") or {}, "data", source))
        train = TrainConfig(**_merge(dataclasses.asdict(TrainConfig()), d.get("train") or {}, "train", source))
        dpo = DPOConfig(**_merge(dataclasses.asdict(DPOConfig()), d.get("dpo") or {}, "dpo", source))
        cfg = cls(model=model, data=data, train=train, dpo=dpo)
        cfg.validate(source)
        return cfg

    def validate(self, source=None) -> None:
        t, dc = self.train, self.data
        checks = [
            (t.batch_size >= 1, "train.batch_size must be at least 1"),
            (t.grad_accum >= 1, "train.grad_accum must be at least 1"),
            (t.max_steps >= 1, "train.max_steps must be at least 1"),
            (t.lr > 0 and t.min_lr >= 0, "train.lr must be positive and train.min_lr not negative"),
            (t.warmup_steps >= 0, "train.warmup_steps must not be negative"),
            (t.dtype in ("auto", "bf16", "fp32"), "train.dtype must be one of auto, bf16, fp32"),
            (t.device in ("auto", "cpu", "cuda"), "train.device must be one of auto, cpu, cuda"),
            (t.threads >= 0, "train.threads must not be negative"),
            (t.log_interval >= 1 and t.ckpt_interval >= 1, "train.log_interval and train.ckpt_interval must be at least 1"),
            (dc.crop in ("random", "prefix"), "data.crop must be 'random' or 'prefix'"),
            (self.dpo.beta > 0 and self.dpo.lr > 0, "dpo.beta and dpo.lr must be positive"),
            (self.dpo.max_steps >= 1 and self.dpo.batch_pairs >= 1 and self.dpo.grad_accum >= 1,
             "dpo.max_steps, dpo.batch_pairs and dpo.grad_accum must be at least 1"),
            (self.dpo.log_interval >= 1 and self.dpo.ckpt_interval >= 1,
             "dpo.log_interval and dpo.ckpt_interval must be at least 1"),
            (dc.geometry_points >= 1 and dc.topology_points >= 1, "data.*_points must be at least 1"),
            (0 < dc.scale_min <= dc.scale_max, "data.scale_min must be positive and at most data.scale_max"),
        ]
        for ok, why in checks:
            if not ok:
                raise ConfigError(source, why)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n"


def _merge(defaults: dict, given: dict, where: str, source) -> dict:
    """defaults updated by given, recursively; unknown keys and wrong types raise ConfigError."""
    if not isinstance(given, dict):
        raise ConfigError(source, f"{where} must be a table, not {type(given).__name__}")
    out = dict(defaults)
    for key, value in given.items():
        path = f"{where}.{key}"
        if key not in defaults:
            known = ", ".join(sorted(defaults))
            raise ConfigError(source, f"unknown key {path} (known in {where}: {known})")
        default = defaults[key]
        if isinstance(default, dict):
            out[key] = _merge(default, value, path, source)
        else:
            out[key] = _coerce(default, value, path, source)
    return out


def _coerce(default, value, path: str, source):
    """value checked against the default's type (int where a float is expected is fine)."""
    if default is None or value is None:
        return value
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(default, str):
        if isinstance(value, str):
            return value
    elif isinstance(default, (list, tuple)):
        if isinstance(value, (list, tuple)):
            return type(default)(value)
    else:
        return value
    raise ConfigError(source, f"{path} must be {_type_name(default)}, not {value!r}")


def _type_name(v) -> str:
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(type(v), type(v).__name__)


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"train.lr=1e-3"`` -> (["train", "lr"], 0.001). The value is read as TOML, else a string."""
    if "=" not in text:
        raise ConfigError(None, f"override {text!r} is not key=value (e.g. train.lr=1e-3)")
    key, raw = text.split("=", 1)
    parts = key.strip().split(".")
    if len(parts) < 2 or not all(parts):
        raise ConfigError(None, f"override {text!r}: the key must be a dotted path like train.lr")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return parts, value


def apply_overrides(d: dict, overrides) -> dict:
    """A copy of nested dict ``d`` with each ``key.sub=value`` override set (checked later)."""
    out = json.loads(json.dumps(d))
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(None, f"override {text!r}: {p} is a value, not a table")
            node = nxt
        node[parts[-1]] = value
    return out


def read_toml(path) -> dict:
    text = read_text(path, ConfigError, "config file", missing="no such config file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, f"not valid TOML ({exc})") from None


def load_config(path=None, overrides=()) -> RunConfig:
    """The RunConfig of TOML file ``path`` (None: all defaults) with ``overrides`` applied.

    Errors in the file name the file; errors in an override name the override (path None).
    """
    d = read_toml(path) if path is not None else {}
    RunConfig.from_dict(d, source=path)  # the file alone must be valid: blame it, not an override
    if not overrides:
        return RunConfig.from_dict(d, source=path)
    return RunConfig.from_dict(apply_overrides(d, overrides), source=None)
