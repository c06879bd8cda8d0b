"""RolloutMedia: every few validations, a rollout video and still strip to the dashboard loggers."""

from __future__ import annotations

from pathlib import Path

import imageio
import lightning.pytorch as pl
from lightning.pytorch.loggers import TensorBoardLogger, WandbLogger
from tensorboard.compat.proto.summary_pb2 import Summary

from dpi.visual.video import predicted_view, strip_image, write_video


class RolloutMedia(pl.Callback):
    """Renders the first valid rollout (its first `frames` frames) with the model as it is, every
    `every_n_validations` validations, into `<dirpath>/rollout_step<k>.gif`; wandb and TensorBoard get
    the video and the strip. Nothing is rendered where no such logger is attached."""

    def __init__(self, dirpath: str, every_n_validations: int = 4, frames: int = 60, stride: int = 2, dpi: int = 50):
        self.dirpath = Path(dirpath)
        self.every = every_n_validations
        self.frames, self.stride, self.dpi = frames, stride, dpi
        self.validations = 0

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        media_loggers = [lg for lg in trainer.loggers if isinstance(lg, WandbLogger | TensorBoardLogger)]
        datamodule = getattr(trainer, "datamodule", None)
        if trainer.sanity_checking or not media_loggers or datamodule is None:
            return
        self.validations += 1
        if (self.validations - 1) % self.every:
            return
        rollout = datamodule.rollouts["valid"].rollout(0).first_frames(self.frames)
        step = trainer.global_step
        view = predicted_view(pl_module.model, rollout, f"{pl_module.scene.name}: valid rollout 0, step {step}")
        video = self.dirpath / f"rollout_step{step}.gif"
        write_video(view, video, fps=10, stride=self.stride, dpi=self.dpi)
        strip = strip_image(view, self.dpi)
        for logger in media_loggers:
            if isinstance(logger, WandbLogger):
                import wandb

                logger.experiment.log(
                    {
                        "valid/rollout_video": wandb.Video(str(video), format="gif"),
                        "valid/rollout_strip": wandb.Image(strip),
                        "trainer/global_step": step,
                    }
                )
            else:
                writer = logger.experiment
                writer.add_image("valid/rollout_strip", strip, step, dataformats="HWC")
                writer._get_file_writer().add_summary(gif_summary("valid/rollout_video", video), step)


def gif_summary(tag: str, gif: Path) -> Summary:
    """A TensorBoard image summary holding an animated GIF, which its Images tab plays. (torch's
    `add_video` makes the same summary, but encodes the GIF with moviepy, which we do not install.)"""
    height, width = imageio.v3.imread(gif, index=0).shape[:2]
    image = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=gif.read_bytes())
    return Summary(value=[Summary.Value(tag=tag, image=image)])
