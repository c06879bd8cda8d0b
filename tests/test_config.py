import subprocess
import sys
from pathlib import Path

import pytest
from hydra.utils import instantiate
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger, WandbLogger
from omegaconf import OmegaConf

from dpi.errors import ConfigError
from dpi.materials import Material
from dpi.scene import Scene
from tests.helpers import ENVS, ROOT, compose_config


@pytest.mark.parametrize("env", ENVS)
def test_every_env_composes_into_a_scene(env, tmp_path):
    cfg = compose_config("train", [f"env={env}"], tmp_path)
    scene = Scene.from_config(cfg.env)
    assert scene.name == env
    assert scene.dt == pytest.approx(1 / 60)
    assert cfg.model.roots == cfg.env.roots
    assert cfg.datamodule.data_dir == f"{tmp_path}/data"


def test_scenes_model_only_what_they_need(tmp_path):
    scenes = {env: Scene.from_config(compose_config("train", [f"env={env}"], tmp_path).env) for env in ENVS}
    assert scenes["fluidfall"].materials == {Material.FLUID} and not scenes["fluidfall"].shapes
    assert [o.hierarchy for o in scenes["boxbath"].objects] == [True, False]
    assert scenes["fluidshake"].num_shapes == 5 and not any(o.hierarchy for o in scenes["fluidshake"].objects)
    assert scenes["ricegrip"].has_plastic and scenes["ricegrip"].history == 3 and scenes["ricegrip"].roots == 30


def test_the_env_picks_its_cpu_recipe_and_the_paper_preset_drops_it(tmp_path):
    typed = compose_config("train", ["env=ricegrip"], tmp_path)
    assert typed.model.particle_hidden == 64 and typed.task.velocity_noise == 0.02 and typed.task.pushforward == 3
    assert typed.trainer.max_steps == 4000 and typed.bootstrap_rollouts == 60 and "max_time" not in typed.trainer
    assert typed.model.layer_norm  # RiceGrip's recipe; the paper's architecture has none
    named = compose_config("train", ["experiment=cpu_fluidshake"], tmp_path)
    assert named.env.name == "fluidshake" and named.task.velocity_noise == 0.05
    assert named.trainer.max_steps == 3000  # the fluidshake recipe, not the default env's
    assert named.model.contain and named.task.pushforward_pull == 0.2 and "ema" in named.callbacks
    assert 0 < named.trainer.val_check_interval < 1  # a fraction of an epoch: a short run validates too
    assert compose_config("train", ["env=fluidfall"], tmp_path).bootstrap_rollouts == 200
    paper = compose_config("train", ["experiment=paper_ricegrip"], tmp_path)
    assert paper.model.particle_hidden == 200 and paper.model.relation_hidden == 300
    assert not paper.model.layer_norm
    boxbath = compose_config("train", ["env=boxbath"], tmp_path)
    assert boxbath.model.layer_norm and "EMAWeightAveraging" in boxbath.callbacks.ema._target_
    assert "ema" not in compose_config("train", ["experiment=paper_boxbath"], tmp_path).callbacks
    paper_shake = compose_config("train", ["experiment=paper_fluidshake"], tmp_path)
    assert not paper_shake.model.contain and paper_shake.task.pushforward_pull == 1.0
    assert paper.task.velocity_noise == 0.0 and paper.task.pushforward == 0 and paper.task.lr == 1e-4
    assert paper.trainer.get("max_steps", -1) == -1 and paper.trainer.max_epochs == 19
    assert compose_config("train", ["env=ricegrip", "task.velocity_noise=0.05"], tmp_path).task.velocity_noise == 0.05


def scene_of_model(*overrides) -> Scene:
    cfg = compose_config("train", list(overrides))
    return Scene.for_model(*(OmegaConf.to_container(c, resolve=True) for c in (cfg.env, cfg.model)))


def test_roots_override_reaches_the_scene_the_model_and_datamodule_share():
    assert scene_of_model("env=ricegrip", "model.roots=12").roots == 12
    assert scene_of_model("env=ricegrip").roots == 30  # the env's default
    assert not any(o.hierarchy for o in scene_of_model("env=ricegrip", "model=dpi_nohier").objects)
    assert all(o.hierarchy for o in scene_of_model("env=boxbath", "model=hrn").objects)


def test_cfg_job_prints_the_composed_config():
    out = subprocess.run(
        [sys.executable, "-m", "dpi.train", "env=ricegrip", "model.roots=30", "--cfg", "job"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "name: ricegrip" in out
    assert "roots: 30" in out.split("model:")[1]


@pytest.mark.parametrize(
    "override, message",
    [
        ("env=ricegrp", "Could not find 'env/ricegrp'"),
        ("model.rootz=3", "Key 'rootz' is not in struct"),
    ],
)
def test_bad_overrides_fail_at_start_with_hydras_message(override, message):
    result = subprocess.run(
        [sys.executable, "-m", "dpi.train", override, "--cfg", "job"], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode != 0
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_bad_value_fails_with_one_line_naming_the_key(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "dpi.train", "env.neighbor_radius=-1", f"paths.root_dir={tmp_path}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["error: env.neighbor_radius: expected > 0, got -1.0"]


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda env: env.objects[0].__setitem__("material", "goo"), "env.objects[0].material"),
        (lambda env: env.__setitem__("frames", 0), "env.frames"),
        (lambda env: env.boundary.__setitem__("lower", [0.0]), "env.boundary.lower"),
        (lambda env: env.__setitem__("objects", []), "env.objects"),
    ],
)
def test_scene_errors_name_the_key(edit, key, tmp_path):
    env = compose_config("train", ["env=boxbath"], tmp_path).env
    edit(env)
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        Scene.from_config(env)


def test_negative_roots_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="model.roots"):
        Scene.from_config(compose_config("train", ["env=boxbath"], tmp_path).env).with_hierarchy(-1)


@pytest.mark.parametrize(
    "logger, names",
    [
        ("csv", ["csv"]),
        ("tensorboard", ["tensorboard"]),
        ("wandb", ["wandb"]),
        ("many", ["csv", "tensorboard", "wandb"]),
        ("none", []),
    ],
)
def test_logger_choices_instantiate(logger, names, tmp_path):
    cfg = compose_config("train", [f"logger={logger}"], tmp_path)
    assert sorted(cfg.get("logger") or {}) == sorted(names)
    kinds = {"csv": CSVLogger, "tensorboard": TensorBoardLogger, "wandb": WandbLogger}
    for name in names:
        made = instantiate(cfg.logger[name])
        assert type(made) is kinds[name]
        assert Path(made.save_dir) == tmp_path / "run"  # every logger writes into the run dir
        if name == "csv":
            assert Path(made.log_dir) == tmp_path / "run" / "csv"
        if name == "wandb":
            assert made._offline  # no network: offline unless asked


@pytest.mark.parametrize("trainer", ["cpu", "gpu", "ddp"])
def test_trainer_choices_compose(trainer, tmp_path):
    cfg = compose_config("train", [f"trainer={trainer}"], tmp_path)
    assert cfg.trainer._target_ == "lightning.pytorch.Trainer"
    assert cfg.trainer.default_root_dir == str(tmp_path / "run")


def test_callbacks_and_debug_compose(tmp_path):
    cfg = compose_config("train", ["debug=fast", "callbacks=none"], tmp_path)
    assert cfg.trainer.limit_train_batches == 3 and list(cfg.get("callbacks")) == ["ema"]  # the recipe's average
    assert not compose_config("train", ["callbacks=none", "~callbacks.ema"], tmp_path).get("callbacks")
    callbacks = compose_config("train", [], tmp_path).callbacks
    assert callbacks.model_checkpoint.dirpath == str(tmp_path / "run" / "checkpoints")
