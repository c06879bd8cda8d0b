# An exponential moving average of the weights, as a recipe adds it (`- /callbacks/average@callbacks.ema: ema`);
# `callbacks=ema` adds the same settings to the default callbacks (callbacks/ema.yaml).
_target_: lightning.pytorch.callbacks.EMAWeightAveraging
decay: 0.999
update_starting_at_step: 100   # the first steps move too far for an average to follow
