"""Shipped checkpoints: each loads and rolls out as `pretrained:<name>`; where FleX's reference rollouts
are present each reproduces the FleX figure it was shipped with; shipping keeps only what loading needs."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import torch

from dpi import pretrained
from dpi.bench.pretrained import flex_mse, median_run, record
from dpi.evaluation import evaluate_split
from dpi.experiments import checkpoint_metrics
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.simulator import LearnedSimulator
from tasks.checkpoints import KEPT, load_task, ship_checkpoint
from tests.helpers import ROOT, compose_config, needs_reference, reference_dir

SHIPPED = pretrained.names()


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_checkpoint_rolls_out_a_simulated_rollout(name, simulated_data):
    task = load_task(f"pretrained:{name}")
    valid = RolloutSet(split_paths(simulated_data, task.scene.name, "valid"))
    result = evaluate_split(LearnedSimulator(task.model), valid, max_rollouts=1, progress=False)
    assert 0 < result["rollout_mse"] < math.inf
    assert pretrained.records()[name]["env"] == task.scene.name


@pytest.mark.parametrize("setting, contained", [([], True), (["contain=true"], True), (["contain=false"], False)])
def test_evaluate_keeps_the_checkpoints_containment_unless_told(
    setting, contained, simulated_data, tmp_path, monkeypatch
):
    seen = []
    monkeypatch.setattr(checkpoint_metrics, "evaluate_split", lambda simulator, *a: seen.append(simulator) or {})
    cfg = compose_config("evaluate", ["ckpt=pretrained:fluidshake", f"data={simulated_data}", *setting], tmp_path)
    checkpoint_metrics.evaluate(cfg)
    assert seen[0].contain is contained  # the shipped FluidShake model is contained


@needs_reference
@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_checkpoint_reproduces_its_flex_figure(name):
    recorded = pretrained.records()[name]["flex_rollout_mse"]
    assert flex_mse(pretrained.resolve(f"pretrained:{name}"), reference_dir()) == pytest.approx(recorded, rel=0.01)


def test_shipping_keeps_the_median_seed_with_what_loading_needs(simulated_data, tmp_path):
    runs = []
    for seed in (0, 1, 2):
        run = tmp_path / f"seed{seed}"
        args = ["env=fluidfall", "debug=fast", "model.effect=8", "model.particle_hidden=8", "model.relation_hidden=8"]
        args += [f"seed={seed}", f"paths.data_dir={simulated_data}", f"hydra.run.dir={run}", "flex_eval=false"]
        args += ["logger=none", "task.rollouts_per_validation=0", "select_on=valid/loss", f"paths.root_dir={tmp_path}"]
        subprocess.run([sys.executable, "-m", "dpi.train", *args], cwd=ROOT, check=True, capture_output=True)
        runs.append(run)
    chosen = median_run(runs)
    errors = {run: json.loads((run / "metrics.json").read_text())["rollout_mse"] for run in runs}
    assert sorted(errors.values())[1] == errors[chosen]
    shipped = ship_checkpoint(chosen / "checkpoints" / "best.ckpt", tmp_path / "package" / "fluidfall.ckpt")
    kept = torch.load(shipped, weights_only=False)
    assert set(kept) == set(KEPT)  # the weights and what rebuilds the model; no optimiser or loop state
    full = torch.load(chosen / "checkpoints" / "best.ckpt", weights_only=False)
    for key, weight in full["state_dict"].items():
        assert torch.equal(kept["state_dict"][key], weight)
    pretrained.set_record("fluidfall", record(chosen, runs, 1.0, 1), tmp_path / "package")
    figures = pretrained.records(tmp_path / "package")["fluidfall"]
    assert figures["seeds_valid_rollout_mse"] == sorted(errors.values()) and figures["steps"] == 3
    assert figures["command"].startswith("python -m dpi.train env=fluidfall debug=fast")
    loaded = load_task(pretrained.resolve("pretrained:fluidfall", tmp_path / "package"))
    assert loaded.scene.name == "fluidfall"
