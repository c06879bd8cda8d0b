"""The benchmarks' library (dpi.bench): each measure on tiny models and data returns numbers that agree
with what they count, and its tables say what the numbers say."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from dpi.bench import (
    batched,
    control_report,
    flex_compare,
    hard_cases,
    physical,
    scaling,
    seeds,
    stability,
    steps,
    training,
)
from dpi.bench.markdown import table
from dpi.bench.runs_table import against_constant_velocity, seed_rows
from dpi.experiments.tables import DIVERGED
from dpi.io.rollouts import RolloutFile
from dpi.model.flops import MatrixProduct
from dpi.simulator import LearnedSimulator
from tests.helpers import TINY, Diverging, env_of, tiny_model


def valid_rollouts(data, env):
    with RolloutFile(data / env / "valid.h5") as f:
        return [f.rollout(i) for i in range(len(f))]


def test_a_markdown_table_aligns_numbers_right():
    assert table(["a", "b"], [[1, "x"]]) == ["| a | b |", "| --- | ---: |", "| 1 | x |"]


def test_the_floor_counts_each_product_as_often_as_it_occurs():
    one = steps.floor_ms([MatrixProduct(64, 16, 16)], torch.device("cpu"))
    assert one > 0
    three = steps.floor_ms([MatrixProduct(64, 16, 16, count=3)], torch.device("cpu"))
    assert 1.5 * one < three < 6 * one  # the same shape, timed again: about three times one


def test_step_timing_measures_the_fast_reference_and_bf16_models_on_the_same_graphs(simulated_data):
    r = steps.measure("fluidfall", str(simulated_data), "recipe", TINY, 2, "grid", "cpu")
    assert r["particles"] > 0 and r["relations"] > r["particles"]  # self-relations and neighbours
    assert min(r["graph_ms"], r["model_ms"], r["reference_ms"], r["bf16_ms"], r["floor_ms"]) > 0
    assert r["reference_gflop"] >= r["gflop"] > 0  # the direct computation does every product per relation
    assert len(steps.step_table([r])) == 3 and steps.row(r)[0] == "fluidfall"


def test_batched_rollouts_time_every_batch_size_on_the_same_steps(simulated_data):
    simulator = LearnedSimulator(tiny_model("fluidfall", simulated_data).eval())
    rollouts = [r.first_frames(8) for r in valid_rollouts(simulated_data, "fluidfall")]
    rows = batched.measure(simulator, rollouts, [1, 2], repeats=1)
    assert [r["batch"] for r in rows] == [1, 2] and rows[0]["speedup"] == 1.0
    assert all(r["steps"] == sum(x.num_frames - 1 - simulator.scene.history for x in rollouts) for r in rows)
    assert all(r["floor_ms"] > 0 and r["at_most"] > 0 and r["graph"] > 0 and r["model"] > 0 for r in rows)
    assert batched.row(rows[1], threads=1)[2] == "2"


def long_scenes(data, env):
    rollouts = valid_rollouts(data, env)
    return {"env": env_of(env), "long": rollouts, "2x": rollouts[:1], "4x": rollouts[1:]}


def test_hard_cases_count_a_diverging_model_as_diverged_everywhere(simulated_data, tmp_path):
    model = tiny_model("fluidfall", simulated_data).eval()
    scenes = long_scenes(simulated_data, "fluidfall")
    kept = hard_cases.measure(tmp_path / "best.ckpt", model, scenes, factor=10)
    assert kept["diverged"] == 0 and np.isfinite(kept["mse_long"]) and kept["rollouts"] == len(scenes["long"])
    assert kept["mse_at_1x"] >= 0 and kept["particles_2x"] == scenes["2x"][0].num_particles
    lost = hard_cases.measure(tmp_path / "best.ckpt", Diverging(model), scenes, factor=10)
    assert lost["diverged"] == 1.0 and lost["mse_long"] == float("inf")
    assert lost["physical"] == 0.0 and lost["outside_m"] == float("inf")
    text = hard_cases.table([kept, lost], factor=10)
    assert "0% of 2" in text and "100% of 2" in text and f"{DIVERGED:g}" in text
    assert "| nan / nan |" in text.splitlines()[-1]  # the diverged model's last frame has no statistics
    assert hard_cases.ratio_range([0.5, 1.234]) == "0.50-1.23" and hard_cases.ratio_range([1.0, 1.001]) == "1.00"


def test_the_seed_spread_gives_the_largest_error_over_the_smallest():
    runs = [
        {"env": "boxbath", "recipe": "as typed", "seed": s, "valid": v, "flex": f}
        for s, v, f in ((0, 0.01, 0.02), (1, 0.04, None))
    ]
    lines = seeds.spread_table(runs).splitlines()
    assert lines[2].split(" | ")[3:5] == ["0.01 / 0.04", "4.0x"]
    assert "diverged" in lines[2] and lines[2].endswith("|  |")  # no ratio where a seed diverged


def test_scaling_times_a_block_of_fluid_and_its_memory():
    simulator, radius = scaling.setup(threads=1, precision="float32", device="cpu")
    r = scaling.measure(simulator, radius, 300, repeats=1)
    assert r["particles"] == 300 and 300 < r["relations"] < 300 * 100
    assert r["graph_ms"] > 0 and r["model_ms"] > 0 and r["gflop"] > 0 and r["peak_gb"] > 0


def test_training_throughput_splits_a_step_into_its_phases(simulated_data):
    r = training.measure("ricegrip", str(simulated_data), batch=2, workers=0, steps=2)
    assert r["steps_per_s"] > 0 and r["samples_per_s"] == pytest.approx(2 * r["steps_per_s"])
    assert sum(r[p] for p in training.PHASES) == pytest.approx(100)


def test_the_flex_comparison_marks_figures_off_by_more_than_a_quarter(simulated_data):
    rollouts = valid_rollouts(simulated_data, "ricegrip")
    ours = flex_compare.mean_figures(rollouts, 1 / 60)
    assert ours["spacing_first"] > 0 and "finger_contacts" in ours and "shape_speed_mean" in ours
    same, within = flex_compare.env_table("ricegrip", "replay", ours, ours)
    assert within == len(ours) and "**off**" not in same
    moved = {**ours, "spacing_last": 2 * ours["spacing_last"]}
    off, within = flex_compare.env_table("ricegrip", "replay", moved, ours)
    assert within == len(ours) - 1 and "| spacing_last |" in off and "2.00 **off**" in off


def test_the_control_report_pools_episodes_and_scores_the_estimates():
    episode = {"truth": {"stiffness": 0.2}, "methods": {}}
    episodes = []
    for chamfer, estimate in ((0.1, 0.3), (0.3, 0.5)):
        run = {"chamfer": chamfer, "plan_seconds_per_step": 1.0, "model_steps": 10, "sim_steps": 5}
        episodes.append({**episode, "methods": {"rs_to_id": {**run, "estimate": {"stiffness": estimate}}}})
    lines = control_report.method_table(episodes)
    assert lines[2].startswith("| rs_to_id | 0.2000 | 0.1000 |")
    errors = control_report.identification_table(episodes, {"stiffness": (0.0, 1.0)})
    assert errors[2] == "| stiffness | 0.200 | 0.300 | 2 |"  # |0.3-0.2|, |0.5-0.2| against the middle's 0.3


def test_the_control_report_states_each_pairs_difference_against_its_standard_error():
    def episode(rs, rs_to, guess, identified):
        chamfers = {"rs": rs, "rs_to": rs_to, "rs_to_mpc_guess": guess, "rs_to_id": identified}
        return {"methods": {m: {"chamfer": c} for m, c in chamfers.items()}}

    # rs - rs_to: 0.02, 0.04, 0.03 (mean 0.03, standard error 0.0058); the guess - rs_to_id: +-0.01
    episodes = [episode(0.12, 0.10, 0.2, 0.21), episode(0.14, 0.10, 0.2, 0.19), episode(0.13, 0.10, 0.2, 0.2)]
    lines = control_report.paired_table(episodes)
    assert len(lines) == 4  # pairs with a method not run are left out
    assert lines[2] == "| rs - rs_to | 0.0300 | 0.0058 | 5.2 | beyond 2 standard errors |"
    assert lines[3] == "| rs_to_mpc_guess - rs_to_id | 0.0000 | 0.0058 | 0.0 | within 2 standard errors |"
    flipped = control_report.paired_table([episode(0.10, 0.12 + i / 100, 0, 0) for i in range(3)])
    assert flipped[2].endswith("| reversed |")


def test_the_control_report_tracks_the_estimate_after_each_part():
    def record(errors, guess):
        return {
            "methods": {"rs_to_id": {"identification": {"creep": {"estimate_error": errors, "guess_error": guess}}}}
        }

    lines = control_report.identification_by_part([record([0.3, 0.1], 0.25), record([0.1, 0.1], 0.15)])
    assert lines[0] == "| parameter | starting guess | after part 1 | after part 2 |"
    assert lines[2] == "| creep | 0.200 | 0.200 | 0.100 |"


def test_fresh_rollouts_for_batching_come_from_the_envs_sampler():
    rollouts = batched.fresh_rollouts("fluidfall", 2, 5)
    assert [r.num_frames for r in rollouts] == [5, 5]
    assert not np.array_equal(rollouts[0].positions[0], rollouts[1].positions[0])  # seeds 2000 and 2001


def test_hard_cases_grow_the_scenes_they_are_asked_to():
    env = OmegaConf.create(env_of("fluidfall"))
    bigger = hard_cases.with_overrides(env, hard_cases.LARGER["fluidfall"][0])
    assert bigger.randomization.small_drop.cube == 5 and env.randomization.small_drop.cube != 5


@pytest.mark.parametrize("env", ["boxbath", "fluidshake"])
def test_a_rollout_is_physical_inside_its_bounds_with_the_truths_statistics(env, simulated_data):
    truth = valid_rollouts(simulated_data, env)[0]
    boundary = env_of(env)["boundary"]
    container = bool(env_of(env).get("container", False))
    assert physical.check_rollout(truth.positions, truth, boundary, container)["physical"]
    step = physical.spacing(truth.positions[0])
    escaped = truth.positions.copy()
    _, upper = physical.scene_bounds(truth, boundary, container)  # BoxBath's bath wall; FluidShake's moving box
    escaped[5:, 0, 0] = upper[5:, 0] + 2 * step
    out = physical.check_rollout(escaped, truth, boundary, container)
    assert not out["inside"] and out["outside_m"] == pytest.approx(2 * step, rel=1e-3)
    clumped = truth.positions.copy()
    clumped[-1] = clumped[-1].mean(0) + 0.5 * (clumped[-1] - clumped[-1].mean(0))  # half the spacing
    out = physical.check_rollout(clumped, truth, boundary, container)
    assert out["inside"] and not out["statistics_close"] and out["last_spacing_ratio"] == pytest.approx(0.5, rel=1e-3)


def test_each_run_is_set_against_constant_velocity_of_its_own_seed_else_the_envs():
    metrics = [
        {"env": "ricegrip", "model": "constant_velocity", "seed": 0, "rollout_mse": 4.0, "flex/rollout_mse": 3.0},
        {"env": "ricegrip", "model": "constant_velocity", "seed": 1, "rollout_mse": 2.0, "flex/rollout_mse": 3.0},
        {"env": "ricegrip", "model": "dpi", "seed": 1, "rollout_mse": 1.0, "flex/rollout_mse": 1.5},
        {"env": "ricegrip", "model": "dpi", "seed": 2, "rollout_mse": 1.0, "flex/rollout_mse": None},
    ]
    rows = [{} for _ in metrics]
    against_constant_velocity(rows, metrics)
    assert rows[2]["constant velocity / this (valid, FleX)"] == "2.0x, 2.0x"  # seed 1's own
    assert rows[3]["constant velocity / this (valid, FleX)"] == "4.0x"  # no seed 2: the env's first; FleX diverged


def test_runs_of_one_command_over_seeds_are_one_row_against_constant_velocity_of_each_seed():
    def run(model, seed, valid, flex):
        return {"env": "boxbath", "model": model, "seed": seed, "train_steps": 10, "train_seconds": 60 * seed + 60,
                "rollout_mse": valid, "flex/rollout_mse": flex}  # fmt: skip

    metrics = [run("dpi", 0, 1.0, 2.0), run("dpi", 1, 3.0, 4.0)] + [
        run("constant_velocity", s, 4.0, 8.0) for s in (0, 1)
    ]
    commands = ["python -m dpi.train env=boxbath", "python -m dpi.train env=boxbath seed=1"]
    commands += [f"python -m dpi.train env=boxbath seed={s} model=constant_velocity" for s in (0, 1)]
    rows, made = seed_rows(commands, metrics)
    assert made == [
        ("python -m dpi.train env=boxbath seed=<k>", [0, 1]),
        ("python -m dpi.train env=boxbath model=constant_velocity seed=<k>", [0, 1]),
    ]
    assert rows[0]["seeds"] == 2 and rows[0]["training minutes"] == 1.5
    assert rows[0]["valid rollout MSE"] == "2 ± 1" and rows[0]["FleX rollout MSE"] == "3 ± 1"
    assert rows[0]["constant velocity / this (valid)"] == "1.3-4.0x"  # 4/3 and 4/1: each against its seed's
    assert rows[0]["constant velocity / this (FleX)"] == "2.0-4.0x" and rows[0]["worst / best seed (FleX)"] == "2.00x"
    assert rows[1]["constant velocity / this (FleX)"] == "" and rows[1]["worst / best seed (FleX)"] == "1.00x"


def test_stability_judges_the_validations_after_the_first_quarter(tmp_path):
    csv = tmp_path / "metrics.csv"
    csv.write_text(
        "epoch,step,train/loss,valid/rollout_mse,valid/cv_rollout_mse\n"
        "0,5,1.0,,\n"  # a training row
        "0,9,,0.5,2.0\n"  # in the first quarter: not judged, but the best so far
        "0,19,,1.0,2.0\n"
        "0,29,,3.0,2.0\n"  # above constant velocity, 6x the best before it
        "0,39,,inf,2.0\n"  # diverged
    )
    history = stability.validation_history(csv)
    assert [step for step, _, _ in history] == [9, 19, 29, 39]
    judged = stability.stability(history, max_steps=40)
    assert judged == {"validations": 3, "above_constant_velocity": 2, "worst_over_best": float("inf")}
    assert stability.stability(history[:3], max_steps=40)["worst_over_best"] == 6.0
