"""The Hydra config tree, installed with the package as `dpi.conf` (entry points read it from there)."""
