# DPI-Net. The parts the graph builder reads; the network itself lands with the model issue.
name: dpi
hierarchy: true              # roots for the objects the env marks as hierarchical
roots: ${env.roots}          # roots per hierarchical object (the paper's ablation varies it)
