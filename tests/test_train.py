import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from dpi.errors import ConfigError, UserError
from dpi.io.rollouts import RolloutFile
from dpi.train import train
from tests.helpers import ENVS, ROOT, compose_config, needs_reference, reference_dir

TINY = ["model.particle_hidden=16", "model.relation_hidden=16", "model.effect=16"]
FAST = [
    "debug=fast",
    "trainer.limit_train_batches=2",
    "trainer.limit_val_batches=1",
    "task.rollouts_per_validation=0",
    "select_on=valid/loss",  # no valid rollouts to select on
    "eval_rollouts=1",
    "flex_eval=false",
]
LEARNED = [(model, env) for model in ("dpi", "dpi_nohier", "dpi_unified", "hrn") for env in ENVS] + [
    ("in", "fluidfall")
]


def run_cli(*args: str) -> dict:
    """Run `python -m <args>` in the repository; the JSON object it prints last."""
    out = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def run_train(tmp_path, data, model, env, *extra):
    overrides = [f"env={env}", f"model={model}", f"paths.data_dir={data}", *FAST, *extra]
    if model != "constant_velocity":
        overrides += TINY
    return train(compose_config("train", overrides, tmp_path))


@pytest.mark.parametrize("model, env", LEARNED)
def test_every_model_trains_a_few_steps(model, env, simulated_data, tmp_path):
    result = run_train(tmp_path, simulated_data, model, env)
    assert result["train_steps"] == 2 and result["model"] == model and result["rollouts"] == 1
    assert 0 < result["rollout_mse"] < math.inf and result["model_ms_per_step"] > 0  # inf: a diverged rollout
    run = tmp_path / "run"
    assert (run / "checkpoints" / "last.ckpt").is_file() and (run / "checkpoints" / "best.ckpt").is_file()
    assert "train/loss" in (run / "csv" / "metrics.csv").read_text()


@pytest.mark.parametrize("env", ["fluidshake", "ricegrip"])
def test_pushforward_and_isotropic_motion_train_a_few_steps(env, simulated_data, tmp_path):
    result = run_train(
        tmp_path,
        simulated_data,
        "dpi",
        env,
        "task.pushforward=2",
        "model.motion_scale=isotropic",
        "datamodule.batch_size=4",
        "trainer.limit_train_batches=4",
    )
    assert result["train_steps"] == 4 and 0 < result["rollout_mse"] < math.inf


def test_the_exponential_schedule_ends_at_its_final_fraction(simulated_data, tmp_path):
    extra = ("task.lr=1e-3", "task.lr_schedule=exponential", "task.lr_final=0.1", "trainer.limit_train_batches=4")
    assert run_train(tmp_path, simulated_data, "dpi", "ricegrip", *extra)["train_steps"] == 4
    saved = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert saved["optimizer_states"][0]["param_groups"][0]["lr"] == pytest.approx(1e-4, rel=1e-6)


def test_keep_validations_saves_every_validations_checkpoint_and_changes_nothing_else(simulated_data, tmp_path):
    extra = ("callbacks=keep_validations", "trainer.limit_train_batches=4", "trainer.val_check_interval=2")
    result = run_train(tmp_path, simulated_data, "dpi", "ricegrip", *extra)
    saved = sorted(p.name for p in (tmp_path / "run" / "checkpoints" / "validations").glob("*.ckpt"))
    assert saved == ["step=2.ckpt", "step=4.ckpt"]
    assert result["checkpoint"].endswith("best.ckpt")


def test_an_unknown_lr_schedule_is_refused(simulated_data, tmp_path):
    with pytest.raises(ConfigError, match="task.lr_schedule: expected one of plateau, exponential"):
        run_train(tmp_path, simulated_data, "dpi", "ricegrip", "task.lr_schedule=cosine")


@pytest.mark.parametrize("env", ENVS)
def test_constant_velocity_needs_no_training(env, simulated_data, tmp_path):
    result = run_train(tmp_path, simulated_data, "constant_velocity", env)
    assert result["train_steps"] == 0 and result["parameters"] == 0 and 0 < result["rollout_mse"] < math.inf


def test_the_complete_graph_refuses_large_scenes(simulated_data, tmp_path):
    with pytest.raises(ConfigError, match="model.max_particles: .* has 1024 particles"):
        run_train(tmp_path, simulated_data, "in", "boxbath")


def test_more_roots_than_particles_fail_before_training(simulated_data, tmp_path, monkeypatch):
    monkeypatch.setattr("lightning.pytorch.Trainer.fit", lambda *a, **k: pytest.fail("training started"))
    with pytest.raises(ConfigError, match="model.roots: 5000 roots for object 'rice' of"):
        run_train(tmp_path, simulated_data, "dpi", "ricegrip", "model.roots=5000")


def test_train_then_evaluate_through_the_cli(simulated_data, tmp_path):
    common = [f"paths.root_dir={tmp_path}", f"paths.data_dir={simulated_data}"]
    trained = run_cli("dpi.train", "env=ricegrip", *FAST, *TINY, *common)
    assert trained["env"] == "ricegrip" and trained["checkpoint"].endswith("best.ckpt")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "dpi.evaluate",
            f"ckpt={trained['checkpoint']}",  # env from the ckpt
            "max_rollouts=1",
            *common,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    evaluated = json.loads(out.strip().splitlines()[-1])
    assert evaluated["rollout_mse"] == pytest.approx(trained["rollout_mse"], rel=1e-5)
    assert evaluated["env"] == "ricegrip" and evaluated["device"] == "cpu"
    bad = subprocess.run(
        [sys.executable, "-m", "dpi.evaluate", "env=boxbath", f"ckpt={trained['checkpoint']}", *common],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines()[-1] == (
        "error: env=boxbath: the checkpoint was trained on ricegrip "
        "(leave env out: a project checkpoint carries its env)"
    )


@pytest.mark.parametrize("bootstrap, rollouts", [("simulate", 3), ("reference", 3)])
def test_train_makes_data_when_there_is_none(bootstrap, rollouts, tmp_path):
    if bootstrap == "reference":
        if not reference_dir().is_dir():
            pytest.skip("reference FleX data not found")
        extra = [f"reference_dir={reference_dir()}"]
    else:
        extra = ["bootstrap_rollouts=3"]
    result = run_train(tmp_path, tmp_path / "data", "dpi", "fluidfall", f"bootstrap={bootstrap}", *extra)
    assert result["train_steps"] == 2
    train = RolloutFile(tmp_path / "data" / "fluidfall" / "train.h5")
    valid = RolloutFile(tmp_path / "data" / "fluidfall" / "valid.h5")
    assert len(train) + len(valid) == rollouts and len(valid) == 1
    assert ("dpi.generate" in train.attrs["generator"]) == (bootstrap == "simulate")


@needs_reference
def test_training_ends_with_the_flex_rollouts_and_evaluate_reads_them_with_the_checkpoints_statistics(
    simulated_data, tmp_path
):
    result = run_train(
        tmp_path, simulated_data, "dpi", "fluidfall", "flex_eval=true", f"reference_dir={reference_dir()}"
    )
    assert result["flex/rollouts"] == 3 and len(result["flex/rollout_mse_per_rollout"]) == 3
    assert 0 < result["flex/rollout_mse"] < math.inf
    common = [f"paths.root_dir={tmp_path}", f"reference_dir={reference_dir()}"]
    evaluated = run_cli("dpi.evaluate", f"ckpt={result['checkpoint']}", "flex=true", "max_rollouts=1", *common)
    # the same model on FleX rollout 0, normalised by its own training statistics (not FleX's stat.h5)
    assert evaluated["rollout_mse"] == pytest.approx(result["flex/rollout_mse_per_rollout"][0], rel=1e-5)
    assert evaluated["data"].endswith("data_FluidFall")


def test_the_stability_leads_train_a_few_steps(simulated_data, tmp_path):
    leads = ["model.layer_norm=true", "task.position_noise=0.003", "task.lr_warmup_steps=4", "callbacks=ema"]
    result = run_train(tmp_path, simulated_data, "dpi", "boxbath", *leads, "callbacks.ema.update_starting_at_step=0")
    assert result["train_steps"] == 2 and 0 < result["rollout_mse"] < math.inf and result["diverged_at_step"] is None
    checkpoint = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert any("_norm." in key for key in checkpoint["state_dict"])
    assert any("EMAWeightAveraging" in key for key in checkpoint["callbacks"])


def test_a_diverging_validation_ends_the_run_and_says_where(simulated_data, tmp_path, capsys):
    from tasks.divergence import DivergenceStop

    stop = DivergenceStop("valid/rollout_mse", factor=10.0)
    one_process = type("Strategy", (), {"reduce_boolean_decision": staticmethod(lambda decision, all=True: decision)})
    trainer = type("Trainer", (), {"sanity_checking": False, "should_stop": False, "global_step": 0})()
    trainer.strategy = one_process()
    for step, value in ((100, 2.0), (200, 1.0), (300, 9.0), (400, 11.0)):
        trainer.global_step, trainer.callback_metrics = step, {"valid/rollout_mse": torch.tensor(value)}
        stop.on_validation_end(trainer, None)
        assert trainer.should_stop == (step == 400) and (stop.diverged_at is not None) == (step == 400)
    assert "diverged at step 400: valid/rollout_mse 11, above 10x the best (1 at step 200)" in capsys.readouterr().out
    stop = DivergenceStop("valid/rollout_mse")
    trainer.should_stop, trainer.callback_metrics = False, {"valid/rollout_mse": torch.tensor(float("nan"))}
    stop.on_validation_end(trainer, None)
    assert trainer.should_stop  # not finite: diverged at any factor


def test_a_shipped_checkpoint_is_named_pretrained_and_an_unknown_name_lists_the_others(tmp_path):
    from dpi import pretrained

    (tmp_path / "ricegrip.ckpt").write_bytes(b"")
    (tmp_path / "boxbath.ckpt").write_bytes(b"")
    assert pretrained.resolve("pretrained:ricegrip", tmp_path) == tmp_path / "ricegrip.ckpt"
    assert pretrained.resolve("outputs/run/checkpoints/best.ckpt", tmp_path) == Path(
        "outputs/run/checkpoints/best.ckpt"
    )
    with pytest.raises(
        UserError,
        match=r"^ckpt=pretrained:ricegrp: no such shipped checkpoint; the package has: "
        r"pretrained:boxbath, pretrained:ricegrip$",
    ):
        pretrained.resolve("pretrained:ricegrp", tmp_path)
    with pytest.raises(UserError, match="the package has: none"):
        pretrained.resolve("pretrained:ricegrip", tmp_path / "empty")


def test_the_plateau_schedule_steps_once_an_epoch_when_validations_come_mid_epoch(simulated_data, tmp_path):
    epochs = ["trainer.max_epochs=3", "trainer.max_steps=-1", "trainer.limit_train_batches=5"]
    run_train(tmp_path, simulated_data, "dpi", "fluidfall", *epochs, "trainer.val_check_interval=0.5")
    checkpoint = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert checkpoint["plateau_state"]["last_epoch"] == 3  # two validations an epoch, the second steps it


def test_each_validation_logs_constant_velocitys_error_on_the_same_rollouts(simulated_data, tmp_path):
    run_train(tmp_path, simulated_data, "dpi", "boxbath", "task.rollouts_per_validation=2", "trainer.max_epochs=2")
    rows = [line.split(",") for line in (tmp_path / "run" / "csv" / "metrics.csv").read_text().splitlines()]
    column = rows[0].index("valid/cv_rollout_mse")
    logged = {float(row[column]) for row in rows[1:] if row[column]}
    floor = run_train(tmp_path / "cv", simulated_data, "constant_velocity", "boxbath", "eval_rollouts=2")
    assert len(logged) == 1 and logged.pop() == pytest.approx(floor["rollout_mse"], rel=1e-6)
