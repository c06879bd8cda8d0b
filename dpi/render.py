"""python -m dpi.render ckpt=<.ckpt> [data=<dir> | flex=true] rollout=<i> out=<file.gif|.mp4>: a rollout video.

Rolls the checkpoint's model out on one rollout of a split and writes ground truth, prediction and the
per-particle error side by side (dpi.visual.video), plus a still strip `<out>.png` for documents.
"""

from __future__ import annotations

import time
from pathlib import Path

import hydra
from omegaconf import DictConfig
from tqdm import tqdm

from dpi.entry import finish, output_dir, setup_process
from dpi.errors import UserError, exit_on_user_error
from dpi.evaluation import load_rollouts, nth_rollout, rollout_source
from dpi.metrics import rollout_metrics
from dpi.visual.video import check_format, predicted_view, write_strip, write_video
from tasks.checkpoints import load_task


def render(cfg: DictConfig) -> dict:
    setup_process(int(cfg.threads))
    out = Path(str(cfg.out))
    check_format(out)
    task = load_task(cfg.ckpt)
    env = dict(task.hparams.env)
    data = rollout_source(env, cfg.data, cfg.flex, str(cfg.reference_dir))
    rollouts = load_rollouts(env, data, cfg.split)
    if not 0 <= int(cfg.rollout) < len(rollouts):
        raise UserError(f"rollout={cfg.rollout}: the {cfg.split} split of {data} has {len(rollouts)} rollouts")
    rollout = nth_rollout(rollouts, int(cfg.rollout))
    if cfg.frames is not None:
        rollout = rollout.first_frames(int(cfg.frames))
    title = f"{env['name']}, {task.hparams.model['name']}: {cfg.split} rollout {cfg.rollout} of {data.name}"
    view = predicted_view(task.model, rollout, title)
    progress = lambda frames: tqdm(frames, desc="frames", unit="frame")
    started = time.perf_counter()
    written = write_video(view, out, int(cfg.fps), int(cfg.stride), int(cfg.dpi), progress)
    result = {
        "video": str(out),
        "frames": written,
        "render_seconds": round(time.perf_counter() - started, 2),
        "threads": int(cfg.threads),
        **rollout_metrics(view.predicted, view.truth, view.material),
    }
    if cfg.strip:
        write_strip(view, out.with_suffix(".png"), int(cfg.dpi))
        result["strip"] = str(out.with_suffix(".png"))
    return result


@hydra.main(config_path="pkg://dpi.conf", config_name="render", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    output_dir(cfg)
    finish(cfg, render(cfg))


if __name__ == "__main__":
    main()
