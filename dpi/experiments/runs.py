"""Finished `dpi.train` runs on disk: each run dir's metrics.json, config and overrides; or the runs of an
earlier report (its report.json), with their env and model configs and the times that report measured."""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import yaml
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from dpi.configs import compose_config
from dpi.errors import UserError

# Overrides that say where or how a run ran, not what it computed (added callbacks, such as one keeping
# every validation's checkpoint, only observe): left out of a run's variant.
NOT_A_SETTING = ("paths.", "hydra.", "logger", "threads=", "trainer.accelerator=", "trainer.devices=", "+callbacks.")
# Overrides that a report shows as columns of their own.
OWN_COLUMN = ("seed=", "env=", "model=", "experiment=")


@dataclass
class Run:
    """One finished training run."""

    dir: Path
    metrics: dict
    config: DictConfig
    overrides: list[str]
    timed: dict | None = None  # its step times as an earlier report measured them (None: not timed yet)
    timed_by: str | None = None  # that report's provenance line
    joined_from: Path | None = None  # the report.json it came from (None: a run dir)
    as_preset: tuple[str, ...] = ()  # overrides that set what the preset composes anyway (`preset_overrides`)

    @property
    def env(self) -> str:
        return self.metrics["env"]

    @property
    def model(self) -> str:
        return self.metrics["model"]

    @property
    def sweep(self) -> str | None:
        return OmegaConf.select(self.config, "sweep_name")

    @property
    def variant(self) -> str:
        """The settings a run changed beyond its env, model, preset and seed (`key=value, ...`)."""
        kept = [o for o in self.overrides if not o.startswith(NOT_A_SETTING + OWN_COLUMN) and o not in self.as_preset]
        return ", ".join(sorted(kept))

    def setting(self, key: str):
        """A config value of the run (interpolations resolved), e.g. `model.roots`."""
        return OmegaConf.select(self.config, key)

    @property
    def has_config(self) -> bool:
        """Whether its env and model configs are known (a run dir; a joined run whose report.json kept them)."""
        return self.joined_from is None or "config" in self.metrics

    @property
    def data_dir(self) -> Path:
        """The run's data dir; a relative one is read from the folder the run was started in."""
        if self.joined_from is not None:
            raise ValueError(f"{self.dir}: a run joined from {self.joined_from} has no data dir")
        path = Path(str(self.setting("paths.data_dir")))
        hydra_file = self.dir / ".hydra" / "hydra.yaml"
        if path.is_absolute() or not hydra_file.is_file():
            return path
        return Path(str(OmegaConf.select(OmegaConf.load(hydra_file), "hydra.runtime.cwd"))) / path

    @property
    def shown_overrides(self) -> list[str]:
        """Its overrides but those saying where or how it ran (folders of one machine, threads, loggers)."""
        return [o for o in self.overrides if not o.startswith(NOT_A_SETTING)]

    @property
    def command(self) -> str:
        return "python -m dpi.train " + " ".join(self.shown_overrides)


def read_run(folder: Path) -> Run:
    """The run in `folder` (it holds metrics.json and .hydra/)."""
    hydra_dir = folder / ".hydra"
    for needed in (folder / "metrics.json", hydra_dir / "config.yaml", hydra_dir / "overrides.yaml"):
        if not needed.is_file():
            raise UserError(f"{folder}: not a finished dpi.train run dir (no {needed.relative_to(folder)})")
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
    except json.JSONDecodeError as error:
        raise UserError(f"{folder / 'metrics.json'}: not JSON ({error})") from None
    if "env" not in metrics or "model" not in metrics:
        raise UserError(f"{folder / 'metrics.json'}: expected the env and model keys of a dpi.train run")
    overrides = [str(o) for o in yaml.safe_load((hydra_dir / "overrides.yaml").read_text()) or []]
    config = OmegaConf.load(hydra_dir / "config.yaml")
    return Run(folder, metrics, config, overrides, as_preset=preset_overrides(config, overrides))


@functools.cache
def _preset(choice: tuple[str, ...]) -> DictConfig | None:
    """The train config that `choice` (env=, model=, experiment=) composes; None where it cannot be composed."""
    try:
        return compose_config("train", choice)
    except (HydraException, OmegaConfBaseException):
        return None


def preset_overrides(config: DictConfig, overrides: list[str]) -> tuple[str, ...]:
    """The overrides that set their key to the value (and type) that the run's preset sets anyway (its env=,
    model= and experiment=, as this package composes them now): a setting a recipe later took up is no longer
    a variant. Each key is compared alone, not the whole config. Empty where the preset cannot be composed
    (an env or experiment this package does not have)."""
    preset = _preset(tuple(o for o in overrides if o.startswith(OWN_COLUMN) and not o.startswith("seed=")))
    if preset is None:
        return ()
    same = []
    for override in overrides:
        key, _, _ = override.lstrip("+~").partition("=")
        if override.startswith(NOT_A_SETTING + OWN_COLUMN) or not key:
            continue
        key = key.split("@")[-1].strip("/").replace("/", ".")
        ran, preset_value = (OmegaConf.select(c, key, default=None) for c in (config, preset))
        if isinstance(ran, DictConfig) and isinstance(preset_value, DictConfig):
            ran, preset_value = OmegaConf.to_container(ran), OmegaConf.to_container(preset_value)
        same_value = ran == preset_value and type(ran) is type(preset_value)  # 1 is not the preset's true
        if same_value and (ran is not None or override.startswith("~")):
            same.append(override)
    return tuple(same)


# What a report.json entry must hold to stand for its run in a later report: its identity, settings,
# and the step times the report measured (`TIMES`, plus `relations_per_step` and `timed_on` where kept);
# with its `config` (env and model) a later report can also time its model again.
TIMES = ("graph_ms_per_step", "model_ms_per_step", "threads")
REPORT_KEYS = ("dir", "env", "model", "overrides", "settings", *TIMES, "timed_by")


def read_report(path: Path) -> list[Run]:
    """The runs of an earlier `dpi.report` (its report.json): their errors, settings and measured times, so
    that a sweep run in parts on different days joins one report without the parts' run dirs."""
    try:
        report = json.loads(path.read_text())
        entries = report["runs"]
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise UserError(f"inputs: {path} is not a dpi.report report.json ({error!r})") from None
    runs = []
    for k, entry in enumerate(entries):
        missing = [key for key in REPORT_KEYS if key not in entry]
        if missing:
            raise UserError(f"inputs: {path}, run {k}: no {', '.join(missing)} (made by an older dpi.report?)")
        config = OmegaConf.create(entry.get("config", {}))
        for key, value in entry["settings"].items():
            OmegaConf.update(config, key, value)
        times = {key: entry[key] for key in TIMES}
        times |= {key: entry[key] for key in ("relations_per_step", "timed_on") if key in entry}
        metrics = {key: value for key, value in entry.items() if value is not None}  # null: not measured
        overrides, as_preset = list(entry["overrides"]), tuple(entry.get("as_preset", ()))
        runs.append(Run(Path(entry["dir"]), metrics, config, overrides, times, entry["timed_by"], path, as_preset))
    for entry in report.get("not_applicable", []):  # a model that does not fit the scene: no times, no errors
        runs.append(Run(Path(entry["dir"]), {**entry, "skipped": True}, OmegaConf.create({}), [], joined_from=path))
    return runs


def cell(run: Run) -> tuple:
    """What a run measures: its env, model, variant and seed (a run of the same cell is a re-run)."""
    return run.env, run.model, run.variant, run.setting("seed")


def find_runs(inputs: list[str | Path]) -> list[Run]:
    """Every finished run at or below each input (a run dir, a sweep dir or any folder of them; or an
    earlier report's report.json), in path order, each once: a run given both as its dir and in a
    report.json is read from its dir, and a run dir replaces a joined run of its cell (a cell re-run, e.g.
    after its recipe changed)."""
    found: dict[Path, Run] = {}
    joined: dict[Path, Run] = {}
    for given in inputs:
        root = Path(str(given))
        if root.is_file() and root.suffix == ".json":
            for run in read_report(root):
                joined.setdefault(run.dir.resolve(), run)
            continue
        if not root.is_dir():
            raise UserError(f"inputs: no such directory {root}")
        folders = [root] if (root / "metrics.json").is_file() else sorted(p.parent for p in root.rglob("metrics.json"))
        folders = [f for f in folders if (f / ".hydra").is_dir()]
        if not folders:
            raise UserError(f"inputs: no finished dpi.train run (metrics.json with .hydra/) in {root}")
        for folder in folders:
            found.setdefault(folder.resolve(), read_run(folder))
    cells = {cell(run) for run in found.values()}
    kept = [run for key, run in joined.items() if key not in found and cell(run) not in cells]
    return list(found.values()) + kept
