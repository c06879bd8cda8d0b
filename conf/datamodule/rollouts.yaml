# dpi.train adds the model's scene and graph settings (scene=, graph_settings=).
_target_: datamodules.rollouts.RolloutDataModule
data_dir: ${paths.data_dir}
neighbor_backend: grid       # grid (cell grid, fastest on CPU), kdtree (scipy) or torch_cluster
batch_size: 4
num_workers: 0
seed: ${seed}
