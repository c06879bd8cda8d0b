"""Every path runs the model and its graphs on the model's device and in its floating-point type."""

import pytest
import torch

from datamodules.pushforward import pushed_forward
from dpi.io.rollouts import RolloutFile
from dpi.simulator import LearnedSimulator
from tests.helpers import compose_config, samples_for, tiny_model


def record_inputs(model):
    """Keep the dtype and device of every floating tensor each forward call receives."""
    seen = []

    def hook(module, args):
        graph = args[0]
        seen.append(
            {
                (key, value.dtype, value.device.type)
                for key, value in graph.items()
                if torch.is_tensor(value) and value.is_floating_point()
            }
        )

    model.register_forward_pre_hook(hook)
    return seen


@pytest.mark.parametrize("env", ["boxbath", "ricegrip"])
def test_rollouts_give_a_float64_model_float64_graphs(env, simulated_data):
    model = tiny_model(env, simulated_data).double()
    seen = record_inputs(model)
    with RolloutFile(simulated_data / env / "valid.h5") as f:
        rollout = f.rollout(0)
    rollout.positions = rollout.positions[:8]  # a few steps are enough
    if rollout.rest_positions is not None:
        rollout.rest_positions = rollout.rest_positions[:8]
        rollout.shape_positions, rollout.shape_quats = rollout.shape_positions[:8], rollout.shape_quats[:8]
    predicted = LearnedSimulator(model).rollout([rollout])[0]
    assert predicted.positions.dtype == rollout.positions.dtype  # predictions come back in the state's type
    assert len(seen) == 8 - 1 - model.scene.history
    assert all(dtype == torch.float64 and device == "cpu" for call in seen for _, dtype, device in call)
    assert {"pos", "vel"} <= {key for key, _, _ in seen[0]}


def test_pushforward_gives_a_float64_model_float64_graphs(simulated_data):
    model = tiny_model("ricegrip", simulated_data).double()
    dataset = samples_for(model, simulated_data, "ricegrip")
    seen = record_inputs(model)
    pushed = pushed_forward(LearnedSimulator(model, dataset.builder), dataset, [(0, 10), (0, 12)], steps=[2, 2])
    assert len(seen) == 2 and all(dtype == torch.float64 for call in seen for _, dtype, _ in call)
    assert pushed.pos.dtype == torch.float32  # the training batch keeps the data's type


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_training_and_a_validation_rollout_run_on_the_gpu(simulated_data, tmp_path):
    from dpi.train import train

    cfg = compose_config(
        "train",
        [
            "env=boxbath",
            "trainer=gpu",
            "debug=fast",
            "trainer.limit_train_batches=3",
            "trainer.limit_val_batches=1",
            "task.rollouts_per_validation=1",
            "task.pushforward=2",
            "eval_rollouts=1",
            "flex_eval=false",
            f"paths.data_dir={simulated_data}",
            "datamodule.num_workers=0",
            "model.particle_hidden=16",
            "model.relation_hidden=16",
            "model.effect=16",
        ],
        tmp_path,
    )
    result = train(cfg)
    assert result["train_steps"] == 3 and torch.isfinite(torch.tensor(result["rollout_mse"]))
