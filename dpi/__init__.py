"""DPI-Net: dynamic particle interaction networks, with their data, graphs and training."""
