"""Where a run's metrics go besides metrics.jsonl: `train.log=[jsonl,tensorboard,wandb]`.

metrics.jsonl is always written (`MetricsLog`); "tensorboard" adds TensorBoard event files under
runs/<name>/tb/ (tensorboardX), "wandb" a Weights & Biases run (offline under runs/<name>/wandb/ unless
the user is logged in; `train.wandb_mode`). Everything is logged on the host, once per chunk and at each
stage's end, from the records the run writes anyway, so the jitted chunk is the same with or without them.

Tags: a chunk's metrics as ``train/<key>`` (a league figure, one value per member, as ``train/<key>/<i>``),
each stage's evaluation as ``eval/<stage>/<path>`` (e.g. ``eval/I/A/time_ratio``; with several seeds also
``eval/<stage>/spread/...``, their sample sd), Table 4 as ``table4/<path>``, and the learning and league
curves as images; the step is the env steps per seed. With seeds=K each seed is its own series: a
TensorBoard run tb/seed<N>/ per seed (tb/ holds the means), W&B keys ``seed<N>/...``.
"""

from __future__ import annotations

import hashlib
import importlib
import netrc
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from jaxpursuit.config import ConfigError
from jaxpursuit.config.schema import TrainConfig

LOGGERS = ("jsonl", "tensorboard", "wandb")
# logger -> (the module it needs, the extra that installs it)
NEEDS = {"tensorboard": ("tensorboardX", "tensorboard"), "wandb": ("wandb", "wandb")}
WANDB_MODES = ("auto", "offline", "online")


def wandb_logged_in() -> bool:
    """Whether W&B has credentials: WANDB_API_KEY, or a netrc entry for its host (what `wandb login` writes)."""
    if os.environ.get("WANDB_API_KEY"):
        return True
    host = urlparse(os.environ.get("WANDB_BASE_URL", "https://api.wandb.ai")).hostname
    try:
        return netrc.netrc().authenticators(host) is not None
    except (FileNotFoundError, netrc.NetrcParseError, OSError):
        return False


def wandb_mode(train: TrainConfig) -> str:
    """"online" or "offline": train.wandb_mode, where "auto" is online only for a logged-in user."""
    mode = train.wandb_mode
    return ("online" if wandb_logged_in() else "offline") if mode == "auto" else mode


def check(train: TrainConfig) -> None:
    """Refuse, in one line naming train.log, a logger that is unknown, whose package is not installed, or
    (wandb online) that has no login; called before the run opens anything."""
    names = list(train.log)
    unknown = [n for n in names if n not in LOGGERS]
    if unknown:
        raise ConfigError(f"train.log: unknown logger(s) {unknown}; choose from {list(LOGGERS)} (got {names})")
    if train.wandb_mode not in WANDB_MODES:
        raise ConfigError(f"train.wandb_mode must be one of {list(WANDB_MODES)} (got {train.wandb_mode!r})")
    for name in names:
        if name in NEEDS:
            module, extra = NEEDS[name]
            try:
                importlib.import_module(module)
            except ImportError:
                raise ConfigError(f"train.log: {name} needs {module}, which is not installed: "
                                  f"pip install -e \".[{extra}]\"") from None
    if "wandb" in names and train.wandb_mode == "online" and not wandb_logged_in():
        raise ConfigError("train.log: wandb with train.wandb_mode=online needs a W&B login (`wandb login` or "
                          "WANDB_API_KEY); use train.wandb_mode=offline or auto")


def scalars(record: Any, prefix: str) -> Iterator[tuple[str, float]]:
    """(tag, value) for every number in a nested record (dicts, lists), skipping text and per-seed parts."""
    if isinstance(record, dict):
        for k, v in record.items():
            if k != "per_seed":
                yield from scalars(v, f"{prefix}/{k}")
    elif isinstance(record, list | tuple):
        for i, v in enumerate(record):
            yield from scalars(v, f"{prefix}/{i}")
    elif isinstance(record, bool | int | float):
        yield prefix, float(record)


def seed_records(record: dict, seeds: int) -> list[dict]:
    """Each seed's own record: a chunk line's "per_seed" lists or an evaluation's "per_seed" records."""
    per_seed = record.get("per_seed")
    if seeds == 1 or per_seed is None:
        return []
    if isinstance(per_seed, list):
        return per_seed
    return [{k: v[i] for k, v in per_seed.items()} for i in range(seeds)]


class RunLoggers:
    """The loggers of `train.log` beyond jsonl, for process 0 of a run in `run_dir` (its name is the W&B
    run's) that trains seeds `seed` .. `seed + seeds - 1`; `hparams` is the run's config as plain data
    (W&B's record of it). `start_step`: on resume, the env steps of the checkpoint resumed from;
    TensorBoard then drops what an earlier session logged after it (as metrics.jsonl is cut back to that
    checkpoint)."""

    def __init__(self, train: TrainConfig, run_dir: Path, seed: int, seeds: int, hparams: dict,
                 start_step: int | None = None) -> None:
        names = set(train.log)
        self.seeds = seeds
        self.seed_names = [f"seed{seed + i}" for i in range(seeds)] if seeds > 1 else []
        self.writers: list[Any] = []  # TensorBoard: the means (or the one seed), then one per seed
        self.wandb: Any = None
        if "tensorboard" in names:
            from tensorboardX import SummaryWriter

            purge = None if start_step is None else start_step + 1
            self.writers = [SummaryWriter(str(run_dir / "tb" / sub), purge_step=purge, flush_secs=30)
                            for sub in ("", *self.seed_names)]
        if "wandb" in names:
            import wandb

            # one W&B run per run directory, so that a resumed run goes on in the same one
            name = Path(run_dir).name
            run_id = f"{name}-{hashlib.sha1(str(Path(run_dir).resolve()).encode()).hexdigest()[:8]}"
            self.wandb = wandb.init(project=train.wandb_project, name=name, id=run_id, resume="allow",
                                    dir=str(run_dir), mode=wandb_mode(train), config=hparams)

    def log(self, record: dict, prefix: str, step: int) -> None:
        """`record`'s numbers under `prefix` at `step`: the means, and each seed's into its own series."""
        parts = [record, *seed_records(record, self.seeds)]
        for i, part in enumerate(parts):
            values = dict(scalars(part, prefix))
            if self.writers:
                for tag, value in values.items():
                    self.writers[i].add_scalar(tag, value, step)
            if self.wandb is not None:
                head = "" if i == 0 else f"{self.seed_names[i - 1]}/"
                self.wandb.log({head + tag: v for tag, v in values.items()}, step=step)
        self.flush()

    def chunk(self, record: dict) -> None:
        """A metrics.jsonl line."""
        self.log({k: v for k, v in record.items() if k != "stage"}, "train", record["env_steps"])

    def evaluation(self, entry: dict, prefix: str) -> None:
        """A stage's record (results.json) or Table 4's, under eval/<stage> or table4."""
        self.log(entry["eval"], prefix, entry["env_steps"])

    def figure(self, tag: str, path: Path, step: int) -> None:
        """A written PNG (a learning curve) as an image."""
        if not Path(path).exists():
            return
        if self.writers:
            from matplotlib import image

            self.writers[0].add_image(tag, image.imread(path)[..., :3], step, dataformats="HWC")
        if self.wandb is not None:
            import wandb

            self.wandb.log({tag: wandb.Image(str(path))}, step=step)
        self.flush()

    def flush(self) -> None:
        for w in self.writers:
            w.flush()

    def close(self) -> None:
        for w in self.writers:
            w.close()
        if self.wandb is not None:
            self.wandb.finish()
