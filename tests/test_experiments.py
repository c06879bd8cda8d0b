"""Sweeps and the report: a tiny ablation sweep through Hydra's joblib launcher, then dpi.report on it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from omegaconf import OmegaConf

from dpi.errors import UserError
from dpi.experiments.figures import label_apart, plt
from dpi.experiments.runs import Run, find_runs, preset_overrides
from dpi.experiments.tables import natural, order_verdict, orderings_table, pareto_front, pooled, spread
from dpi.experiments.timing import run_model, timing_frames
from dpi.resolvers import parallel_jobs
from tests.helpers import ENVS, ROOT, compose_config

TINY_SWEEP = [
    "debug=fast",
    "model.particle_hidden=16",
    "model.relation_hidden=16",
    "model.effect=16",
    "trainer.limit_train_batches=2",
    "trainer.limit_val_batches=1",
    "task.rollouts_per_validation=0",
    "select_on=valid/loss",
    "eval_rollouts=1",
    "flex_eval=false",
]


def cli(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, check=check)


def test_a_tiny_sweep_runs_in_parallel_and_the_report_retimes_every_run(simulated_data, tmp_path):
    sweep = [
        "dpi.train",
        "-m",
        "experiment=ablation_radius_cpu",
        "hydra/launcher=joblib",
        "env.neighbor_radius=0.06,0.1",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        "hydra.sweep.dir=" + str(tmp_path / "sweep"),
        *TINY_SWEEP,
    ]
    cli(*sweep)
    runs = sorted((tmp_path / "sweep").glob("*/metrics.json"))
    assert len(runs) == 2
    assert not list((tmp_path / "sweep").glob("*/media"))  # CSV only: no logger shows media, none rendered
    out = tmp_path / "report"
    printed = cli(
        "dpi.report",
        f"inputs=[{tmp_path / 'sweep'}]",
        f"hydra.run.dir={out}",
        f"reference_dir={tmp_path / 'no_flex'}",
        "timing.steps=3",
        "timing.repeats=1",
    )
    assert json.loads(printed.stdout.strip().splitlines()[-1])["runs"] == 2
    report = json.loads((out / "report.json").read_text())
    keys = {"dir", "env", "model", "overrides", "rollout_mse", "graph_ms_per_step", "model_ms_per_step", "threads"}
    assert len(report["runs"]) == 2 and all(keys <= set(run) for run in report["runs"])
    radii = sorted(o for run in report["runs"] for o in run["overrides"] if o.startswith("env.neighbor_radius="))
    assert radii == ["env.neighbor_radius=0.06", "env.neighbor_radius=0.1"]
    assert all(run["model_ms_per_step"] > 0 and run["threads"] == 1 for run in report["runs"])
    # the wider radius finds more relations on the same frames
    by_radius = {o: run["relations_per_step"] for run in report["runs"] for o in run["overrides"] if "radius" in o}
    assert by_radius["env.neighbor_radius=0.1"] > by_radius["env.neighbor_radius=0.06"]
    text = (out / "report.md").read_text()
    assert "## Ablation: neighbourhood radius d (m)" in text and "## Speed against error" in text
    for figure in ("ablation_radius.png", "speed_error.png"):
        assert (out / figure).stat().st_size > 10_000 and f"]({figure})" in text
    # a later part joins through this report.json: same rows and times, nothing re-timed
    joined = cli("dpi.report", f"inputs=[{out / 'report.json'}]", f"hydra.run.dir={tmp_path / 'joined'}")
    assert "timing every model" not in joined.stdout
    again = json.loads((tmp_path / "joined" / "report.json").read_text())
    same = ("dir", "overrides", "rollout_mse", "graph_ms_per_step", "model_ms_per_step", "settings", "timed_by")
    assert [[r[k] for k in same] for r in again["runs"]] == [[r[k] for k in same] for r in report["runs"]]
    table = text.split("## Rollout MSE per env and model")[1].split("Runs:")[0]
    assert table in (tmp_path / "joined" / "report.md").read_text()
    assert "come from an earlier report" in (tmp_path / "joined" / "report.md").read_text()
    # a new run dir of the env beside the report.json: every model of the env is timed again in one process,
    # the joined run on a model built from its config (its graphs, from the ground truth, are the checkpoint's)
    first = sorted((tmp_path / "sweep").glob("*/metrics.json"))[0].parent
    mixed = cli(
        "dpi.report",
        f"inputs=[{out / 'report.json'},{first}]",
        f"hydra.run.dir={tmp_path / 'mixed'}",
        f"reference_dir={tmp_path / 'no_flex'}",
        "timing.steps=3",
        "timing.repeats=1",
    )
    assert "2 runs: timing every model" in mixed.stdout  # the run in both inputs counts once
    retimed = json.loads((tmp_path / "mixed" / "report.json").read_text())["runs"]
    assert len({run["timed_by"] for run in retimed}) == 1 and retimed[0]["timed_by"] != report["runs"][0]["timed_by"]
    relations = {run["dir"]: run["relations_per_step"] for run in report["runs"]}
    assert {run["dir"]: run["relations_per_step"] for run in retimed} == relations
    assert "timed on a model built from their config" in (tmp_path / "mixed" / "report.md").read_text()
    # a run dir replaces the joined run of its cell (env, model, variant, seed) found elsewhere: a re-run
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps({"runs": [{**run, "dir": f"elsewhere/{k}"} for k, run in enumerate(report["runs"])]}))
    cli(
        "dpi.report",
        f"inputs=[{moved},{first}]",
        f"hydra.run.dir={tmp_path / 'rerun'}",
        "timing.steps=3",
        "timing.repeats=1",
        f"reference_dir={tmp_path / 'no_flex'}",
    )
    rerun = json.loads((tmp_path / "rerun" / "report.json").read_text())["runs"]
    assert len(rerun) == 2 and sum(run["dir"].startswith("elsewhere/") for run in rerun) == 1
    # a report.json made before it kept configs cannot be timed again: refused, naming it
    older = tmp_path / "older.json"
    older.write_text(json.dumps({"runs": [{k: v for k, v in run.items() if k != "config"} for run in report["runs"]]}))
    refused = cli("dpi.report", f"inputs=[{older},{first}]", check=False)
    assert refused.returncode == 2 and f"{older}: its ricegrip runs hold no config" in refused.stderr


def test_a_sweep_job_refuses_to_simulate_the_data_the_others_read(tmp_path):
    done = cli(
        "dpi.train",
        "-m",
        "env=ricegrip",
        "seed=0,1",
        f"paths.root_dir={tmp_path}",
        *TINY_SWEEP,
        check=False,
    )
    assert done.returncode != 0
    assert "a sweep reads data made beforehand: python -m dpi.generate env=ricegrip" in done.stderr
    assert not (tmp_path / "data").exists()


def test_every_sweep_names_its_run_dir_and_varies_its_setting():
    expected = {
        "ablation_roots": "model.roots",
        "ablation_pstep": "model.propagation_steps",
        "ablation_radius": "env.neighbor_radius",
        "ablation_heads": "model.heads",
    }
    for sweep, key in expected.items():
        for name in (sweep, f"{sweep}_cpu"):
            cfg = compose_config("train", [f"experiment={name}"], return_hydra_config=True)
            assert cfg.sweep_name == name
            seeds = ["seed"] if name == "ablation_heads_cpu" else []  # with Table 1's seeds
            assert list(cfg.hydra.sweeper.params) == [key, *seeds]
    for name in ("table1", "table1_cpu"):
        cfg = compose_config("train", [f"experiment={name}"], return_hydra_config=True)
        assert sorted(cfg.hydra.sweeper.params) == ["env", "model", "seed"] and cfg.sweep_name == name
    for env in ENVS:  # Table 1 at CPU scale trains each env's recipe as typed
        cell, typed = (
            compose_config("train", [*part, f"env={env}", "model=hrn"]) for part in (["experiment=table1_cpu"], [])
        )
        assert cell.sweep_name == "table1_cpu" and {**cell, "sweep_name": None} == typed
    epochs = {env: compose_config("train", ["experiment=table1", f"env={env}"]).trainer.max_epochs for env in ENVS}
    assert epochs == {"fluidfall": 13, "boxbath": 5, "fluidshake": 5, "ricegrip": 19}  # as the paper presets
    paper, cpu = (compose_config("train", [f"experiment=ablation_roots{s}"]) for s in ("", "_cpu"))
    assert cpu.model.particle_hidden == 64 and cpu.trainer.max_steps == 4000  # the cpu_ricegrip recipe
    assert paper.model.particle_hidden == 200 and paper.trainer.accelerator == "gpu"


def test_the_joblib_launcher_runs_as_many_jobs_as_the_cores_hold_at_the_threads_asked():
    assert parallel_jobs(1) >= 1
    assert parallel_jobs(10_000) == 1
    assert parallel_jobs(1) >= parallel_jobs(2) >= parallel_jobs(1) // 2
    assert parallel_jobs(1, workers=1) == parallel_jobs(2)  # a loader worker takes a core too
    sweep, single = (compose_config("train", [f"experiment={x}"]) for x in ("ablation_radius_cpu", "cpu_ricegrip"))
    assert sweep.datamodule.num_workers == 0 and single.datamodule.num_workers == 1


def test_the_pareto_front_keeps_what_nothing_beats_in_both_time_and_error():
    points = [(1.0, 5.0), (2.0, 3.0), (3.0, 4.0), (4.0, 1.0), (0.5, 9.0)]
    assert sorted(pareto_front(points)) == [0, 1, 3, 4]


def test_crowded_labels_keep_the_first_and_leave_out_those_that_would_cover_it():
    fig, ax = plt.subplots()
    ax.set_xlim(0, 100), ax.set_ylim(0, 100)
    label_apart(ax, [(10, 10, "roots=30"), (10.5, 10.2, "propagation_steps=2"), (80, 80, "roots=5")])
    assert [t.get_text() for t in ax.texts] == ["roots=30", "roots=5"]
    plt.close(fig)


def test_a_rollout_that_left_the_scene_counts_as_diverged_not_in_the_mean():
    metrics = {"env": "fluidfall", "model": "hrn", "rollout_mse_per_rollout": [0.002, 1.0e35, 0.004, None]}
    run = Run(Path("."), metrics, OmegaConf.create({}), [])
    mean, std, diverged = pooled([run], "rollout_mse")
    assert (mean, diverged) == (pytest.approx(0.003), 2) and std == pytest.approx(0.001)
    assert spread((mean, std, diverged)) == "0.3 ± 0.1 (2 diverged)"


def test_the_report_reads_a_relative_data_dir_from_where_the_run_ran(simulated_data, tmp_path):
    cfg = compose_config("train", ["env=fluidfall", "model=constant_velocity", "paths.data_dir=data"])
    run_dir = tmp_path / "run"
    (run_dir / ".hydra").mkdir(parents=True)
    OmegaConf.save({"hydra": {"runtime": {"cwd": str(simulated_data.parent)}}}, run_dir / ".hydra" / "hydra.yaml")
    run = Run(run_dir, {"env": "fluidfall", "model": "constant_velocity"}, cfg, [])
    assert run_model(run).scene is not None  # statistics of <where it ran>/data, not of the report's cwd
    frames, where = timing_frames(run, tmp_path / "no_flex", steps=2)
    assert where == "valid rollout 0" and frames.num_frames == int(cfg.env.history) + 3


def test_the_report_names_an_input_without_runs(tmp_path):
    with pytest.raises(UserError, match="no finished dpi.train run"):
        find_runs([tmp_path])
    with pytest.raises(UserError, match="no such directory"):
        find_runs([tmp_path / "missing"])
    (tmp_path / "metrics.json").write_text('{"env": "fluidfall"}')
    with pytest.raises(UserError, match="metrics.json is not a dpi.report report.json"):
        find_runs([tmp_path / "metrics.json"])
    (tmp_path / "old.json").write_text('{"runs": [{"dir": "a", "env": "fluidfall", "model": "dpi"}]}')
    with pytest.raises(UserError, match="old.json, run 0: no overrides, settings"):
        find_runs([tmp_path / "old.json"])


def test_a_wandb_offline_sweep_groups_its_runs_and_holds_their_videos_and_metrics(simulated_data, tmp_path):
    sweep = [
        "dpi.train",
        "-m",
        "experiment=ablation_radius_cpu",
        "logger=wandb",
        "env.neighbor_radius=0.06,0.1",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        "callbacks.rollout_media.every_n_validations=1",
        "callbacks.rollout_media.frames=8",
        *[o for o in TINY_SWEEP if not o.startswith(("task.rollouts_per_validation", "select_on"))],
    ]
    env = {**os.environ, "WANDB_MODE": "offline"}
    subprocess.run([sys.executable, "-m", *sweep], cwd=ROOT, capture_output=True, text=True, check=True, env=env)
    runs = sorted((tmp_path / "sweep").glob("*/wandb/offline-run-*"))
    assert len(runs) == 2
    for run in runs:
        assert list((run / "files" / "media" / "videos").rglob("rollout_video_*.gif"))
        assert list((run / "files" / "media" / "images").rglob("rollout_strip_*.png"))
        log = next(run.glob("run-*.wandb")).read_bytes()
        for logged in (b"ablation_radius_cpu", b"valid/rollout_mse", b"train/loss", b"valid/model_ms_per_step"):
            assert logged in log  # the group, and the metrics
    assert len(list((tmp_path / "sweep").glob("*/media/rollout_step*.gif"))) >= 2


def test_tensorboard_gets_the_rollout_video_and_strip(simulated_data, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cli(
        "dpi.train",
        "env=ricegrip",
        "logger=tensorboard",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        f"hydra.run.dir={tmp_path / 'run'}",
        "callbacks.rollout_media.every_n_validations=1",
        "callbacks.rollout_media.frames=8",
        *TINY_SWEEP,
    )
    events = EventAccumulator(str(next((tmp_path / "run").rglob("events.out.tfevents*")).parent), {"images": 0})
    events.Reload()
    video = events.Images("valid/rollout_video")[-1]
    assert video.encoded_image_string.startswith(b"GIF8") and video.width > 100
    assert len(imageio.mimread(video.encoded_image_string, format="GIF")) == 4  # 8 frames at stride 2
    assert events.Images("valid/rollout_strip")


def test_render_writes_a_video_and_a_strip_of_a_checkpoint(simulated_data, tmp_path):
    cli(
        "dpi.train",
        "env=boxbath",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        f"hydra.run.dir={tmp_path / 'run'}",
        *TINY_SWEEP,
    )
    out = tmp_path / "video" / "boxbath.gif"
    printed = cli(
        "dpi.render",
        f"ckpt={tmp_path / 'run' / 'checkpoints' / 'best.ckpt'}",
        f"data={simulated_data}",
        "rollout=1",
        "frames=6",
        "dpi=40",
        f"out={out}",
        f"hydra.run.dir={tmp_path / 'render'}",
    )
    result = json.loads(printed.stdout.strip().splitlines()[-1])
    assert result["frames"] == 6 and result["rollout_mse"] > 0
    frames = imageio.mimread(out)
    assert len(frames) == 6 and frames[0].shape[0] > 100 and not np.array_equal(frames[0], frames[-1])
    strip = imageio.imread(out.with_suffix(".png"))
    assert strip.shape[0] == 3 * frames[0].shape[0]
    ckpt = tmp_path / "run" / "checkpoints" / "best.ckpt"
    bad = cli("dpi.render", f"ckpt={ckpt}", f"out={tmp_path}/x.avi", f"hydra.run.dir={tmp_path / 'bad'}", check=False)
    assert bad.returncode == 2 and "expected a .gif or .mp4" in bad.stderr


def test_ddp_trains_on_two_cpu_processes_and_one_of_them_reports(simulated_data, tmp_path):
    done = cli(
        "dpi.train",
        "env=ricegrip",
        "trainer=ddp",
        "trainer.accelerator=cpu",
        "trainer.devices=2",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        f"hydra.run.dir={tmp_path / 'run'}",
        *TINY_SWEEP,
    )
    printed = [line for line in done.stdout.splitlines() if line.startswith('{"checkpoint"')]
    assert len(printed) == 1  # rank 0 alone evaluates and writes
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["train_steps"] == 2 and metrics["rollout_mse"] > 0


def test_a_sweep_runs_through_the_submitit_local_launcher(simulated_data, tmp_path):
    cli(
        "dpi.train",
        "-m",
        "env=ricegrip",
        "seed=0,1",
        "hydra/launcher=submitit_local",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        *TINY_SWEEP,
    )
    seeds = sorted(json.loads(p.read_text())["train_steps"] for p in (tmp_path / "sweep").glob("*/metrics.json"))
    assert seeds == [2, 2]


def test_the_slurm_launcher_asks_for_as_many_tasks_and_gpus_per_node_as_lightning_has_devices():
    cfg = compose_config(
        "train",
        ["trainer=slurm", "hydra/launcher=slurm", "trainer.devices=8", "trainer.num_nodes=2"],
        return_hydra_config=True,
    )
    launcher = cfg.hydra.launcher
    assert launcher.tasks_per_node == launcher.gpus_per_node == cfg.trainer.devices == 8
    assert launcher.nodes == cfg.trainer.num_nodes == 2 and cfg.trainer.strategy == "ddp"


def test_a_sweep_records_a_model_that_does_not_fit_a_scene_and_goes_on(simulated_data, tmp_path):
    cli(
        "dpi.train",
        "-m",
        "env=boxbath",
        "model=in,constant_velocity",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        *TINY_SWEEP,
    )
    results = {m["model"]: m for m in (json.loads(p.read_text()) for p in (tmp_path / "sweep").glob("*/metrics.json"))}
    assert "the complete graph" in results["in"]["skipped"] and results["constant_velocity"]["rollout_mse"] > 0
    out = tmp_path / "report"
    cli("dpi.report", f"inputs=[{tmp_path / 'sweep'}]", f"hydra.run.dir={out}", "timing.steps=2", "timing.repeats=1")
    assert "Not applicable (the paper's N/A): in on boxbath" in (out / "report.md").read_text()
    assert [run["model"] for run in json.loads((out / "report.json").read_text())["runs"]] == ["constant_velocity"]


def test_variants_sort_by_the_value_of_their_numbers():
    variants = [
        "model.roots=30",
        "model.roots=5",
        "model.roots=10",
        "env.neighbor_radius=0.1",
        "env.neighbor_radius=0.06",
    ]
    assert sorted(variants, key=natural) == [
        "env.neighbor_radius=0.06",
        "env.neighbor_radius=0.1",
        "model.roots=5",
        "model.roots=10",
        "model.roots=30",
    ]


def test_an_override_that_sets_what_the_preset_composes_is_not_a_variant():
    overrides = [
        "env=boxbath",
        "seed=1",
        "model.layer_norm=true",
        "callbacks=ema",
        "model.roots=5",
        "model.motion_scale=isotropic",
    ]
    ran = compose_config("train", overrides)
    same = ("model.layer_norm=true", "callbacks=ema", "model.motion_scale=isotropic", "~callbacks.nope")
    assert preset_overrides(ran, [*overrides, "~callbacks.nope"]) == same
    run = Run(Path("."), {"env": "boxbath", "model": "dpi"}, ran, overrides, as_preset=preset_overrides(ran, overrides))
    assert run.variant == "model.roots=5"
    as_int = ["env=boxbath", "model.layer_norm=1"]  # an int, not the preset's bool
    assert preset_overrides(compose_config("train", as_int), as_int) == ()
    assert preset_overrides(ran, ["env=no_such_env", "model.roots=5"]) == ()  # no preset to compare with


def test_each_ordering_says_whether_it_holds_beyond_the_seeds_spread():
    assert order_verdict([1.0, 1.2], [2.0, 2.2]) == "holds beyond the seeds' spread"
    assert order_verdict([1.0, 2.0], [1.6, 2.2]) == "holds within the seeds' spread"
    assert order_verdict([1.6, 2.2], [1.0, 2.0]) == "reversed within the seeds' spread"
    assert order_verdict([2.0, 2.2], [1.0, 1.2]) == "reversed beyond the seeds' spread"
    assert order_verdict([1.0], [float("inf")]) == "holds (the second diverged)"

    def run(model: str, flex: float, seed: int, overrides: tuple = ()) -> Run:
        metrics = {"env": "boxbath", "model": model, "rollout_mse": 0.5, "flex/rollout_mse_per_rollout": [flex]}
        metrics["flex/rollout_mse"] = flex
        return Run(Path(model), metrics, OmegaConf.create({"seed": seed}), list(overrides))

    runs = [run("dpi", 0.01, 0), run("dpi", 0.03, 1), run("hrn", 0.05, 0), run("hrn", 0.07, 1), run("in", 1.0, 0)]
    runs += [run("dpi", 0.02, 0, ("model.heads=unified",)), run("hrn", 0.09, 1)]  # a second run of seed 1
    rows = orderings_table(runs)
    assert [(r["paper's order"], r["verdict"]) for r in rows] == [
        ("dpi < hrn", "holds beyond the seeds' spread"),
        ("dpi < dpi (model.heads=unified)", "holds within the seeds' spread"),
    ]
    assert rows[0]["first (x1e-2, seeds)"] == "2 ± 1 (2)" and rows[0]["second (x1e-2, seeds)"] == "6.5 ± 1.5 (2)"
    assert rows[0]["judged on"] == "FleX"
    assert order_verdict([float("inf")], [float("inf")]) == "both diverged"
