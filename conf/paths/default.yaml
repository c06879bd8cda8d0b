# Every output goes below these; tests redirect everything with paths.root_dir=<tmp>.
root_dir: .
data_dir: ${paths.root_dir}/data
outputs_dir: ${paths.root_dir}/outputs
output_dir: ${hydra:runtime.output_dir}
