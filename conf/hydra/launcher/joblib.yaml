# hydra/launcher=joblib: the plugin's launcher (hydra-joblib-launcher), with as many parallel jobs as the
# cores hold at `threads` torch threads and `datamodule.num_workers` loader workers each, so parallel
# jobs never oversubscribe the machine.
_target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
n_jobs: ${dpi_jobs:${oc.select:threads,1},${oc.select:datamodule.num_workers,0}}
backend: null
prefer: processes
require: null
verbose: 0
timeout: null
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r
