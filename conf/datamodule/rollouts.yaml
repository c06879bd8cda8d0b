_target_: datamodules.rollouts.RolloutDataModule
data_dir: ${paths.data_dir}
env: ${env}
roots: ${model.roots}
hierarchy: ${model.hierarchy}
hierarchy_all: ${model.hierarchy_all}
relations: ${model.relations}
max_particles: ${model.max_particles}
neighbor_backend: kdtree     # kdtree (scipy, fastest on CPU) or torch_cluster
batch_size: 4
num_workers: 0
seed: ${seed}
