"""The ground-truth particle simulator and its scenes."""
