"""Visualisation: episode recording, trajectory plots, videos and learning curves (matplotlib, Agg)."""
