"""python -m dpi.control env=<fluidshake|ricegrip> [ckpt=<.ckpt>] [control.episodes=N] [control.methods=[...]]

Each episode draws a start and a target (the start under a random plan, in the simulator), then every
method plans with the checkpoint's model (by default the env's shipped one, `pretrained:<env>`) and
executes in the simulator; the score is the Chamfer distance of the result to the target. rs_to_id's
record adds, per parameter, its estimate's error after each executed part and the starting guess's.
Writes `episodes.jsonl` and `episode_<k>.png` into the run dir and prints the summary as the last line.
"""

from __future__ import annotations

import json
import time

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from dpi.control.methods import Planner, PlanSettings, check_methods, identification, mean_identification
from dpi.control.scenes import control_for
from dpi.entry import finish, json_safe, output_dir, setup_process
from dpi.errors import UserError, exit_on_user_error
from dpi.simulator import LearnedSimulator
from dpi.visual.control import write_episode_figure
from tasks.checkpoints import load_task


def seeds(seed: int, episode: int) -> tuple[np.random.Generator, np.random.Generator, int]:
    """The episode's start, its target's plan and its candidates, from (seed, episode) alone."""
    start, target, candidates = np.random.SeedSequence([seed, episode]).spawn(3)
    return np.random.default_rng(start), np.random.default_rng(target), int(candidates.generate_state(1)[0])


def control(cfg: DictConfig) -> dict:
    setup_process(int(cfg.threads))
    task = load_task(cfg.ckpt)
    env = OmegaConf.create(dict(task.hparams.env))
    if env.name != cfg.env.name:
        raise UserError(f"env={cfg.env.name}: ckpt={cfg.ckpt} is a {env.name} checkpoint")
    c = cfg.control
    methods = list(c.methods)
    scene = control_for(env, c)  # the checkpoint's env: the physics its data came from
    check_methods(methods, scene)
    settings = PlanSettings(
        samples=int(c.samples),
        iterations=int(c.iterations),
        lr=float(c.lr),
        replan_every=int(c.replan_every),
        id_iterations=int(c.id_iterations),
        id_lr=float(c.id_lr),
        batch=int(c.batch),
    )
    planner = Planner(LearnedSimulator(task.model), scene, settings)
    run_dir = output_dir(cfg)
    episodes = range(int(c.first_episode), int(c.first_episode) + int(c.episodes))
    per_method: dict[str, list] = {m: [] for m in methods}
    truths: list[dict] = []  # each episode's physical parameters
    bar = tqdm(total=len(episodes) * len(methods), desc=f"control {env.name}", unit="run")
    with (run_dir / "episodes.jsonl").open("w") as log:
        for k in episodes:
            start_rng, target_rng, candidate_seed = seeds(int(c.seed), k)
            start = scene.start(start_rng)
            target_run = start.copy()
            scene.execute_steps(target_run, scene.sample(target_run, target_rng, 1)[0], scene.steps_left(target_run))
            target = target_run.x.astype(np.float32)
            record = {"episode": k, "truth": {n: float(start.attrs[n]) for n in scene.physical_params}, "methods": {}}
            results = {}
            for method in methods:
                bar.set_postfix(episode=k, method=method)
                began = time.perf_counter()
                outcome = planner.run(method, start, target, candidate_seed)
                record["methods"][method] = {
                    "chamfer": outcome.chamfer,
                    "plan_seconds_per_step": outcome.plan_seconds,
                    "model_steps": outcome.model_steps,
                    "sim_steps": outcome.sim_steps,
                    "predicted_chamfer": outcome.predicted,
                    "seconds": time.perf_counter() - began,
                    **({"estimate": outcome.params} if outcome.params else {}),
                }
                if outcome.estimates:
                    ranges = planner.simulator.scene.physical_params
                    record["methods"][method]["identification"] = identification(
                        outcome.estimates, record["truth"], ranges
                    )
                per_method[method].append(record["methods"][method])
                results[method] = (outcome.result, outcome.chamfer)
                bar.update()
            log.write(json.dumps(json_safe(record)) + "\n")
            log.flush()
            if c.figures:
                title = f"{env.name} episode {k}: {task.hparams.model['name']} checkpoint, seed {c.seed}"
                write_episode_figure(run_dir / f"episode_{k}.png", env.name, start.x, target, results, title)
            truths.append(record["truth"])
    bar.close()
    return summary(env.name, len(episodes), per_method, truths)


def summary(env: str, episodes: int, per_method: dict[str, list], truths: list[dict]) -> dict:
    """Mean and std over episodes per method; for rs_to_id the estimates beside the truth."""
    out: dict = {"env": env, "episodes": episodes, "methods": {}}
    for method, runs in per_method.items():
        chamfers = [r["chamfer"] for r in runs]
        entry = {
            "chamfer": float(np.mean(chamfers)),
            "chamfer_std": float(np.std(chamfers)),
            "plan_seconds_per_step": float(np.mean([r["plan_seconds_per_step"] for r in runs])),
            "model_steps": float(np.mean([r["model_steps"] for r in runs])),
            "sim_steps": float(np.mean([r["sim_steps"] for r in runs])),
        }
        if method == "rs_to_id":
            entry["params"] = [{"estimate": r["estimate"], "truth": t} for r, t in zip(runs, truths)]
            entry["identification"] = mean_identification([r["identification"] for r in runs])
        out["methods"][method] = entry
    return out


@hydra.main(config_path="pkg://dpi.conf", config_name="control", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    output_dir(cfg)
    finish(cfg, control(cfg))


if __name__ == "__main__":
    main()
