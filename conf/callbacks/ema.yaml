# The default callbacks and an exponential moving average of the weights: validations, checkpoints and the
# final model use the averaged weights (Lightning's EMAWeightAveraging; training steps the raw ones). The
# same settings as callbacks/average/ema.yaml, which a recipe adds (a recipe cannot override this group),
# so that `callbacks=ema` with such a recipe merges into one average instead of failing.
defaults:
  - default

ema:
  _target_: lightning.pytorch.callbacks.EMAWeightAveraging
  decay: 0.999
  update_starting_at_step: 100   # the first steps move too far for an average to follow
