defaults:
  - cpu
  - _self_
accelerator: gpu
devices: -1
strategy: ddp
sync_batchnorm: false
