"""Visualisation: offscreen video, rerun recordings, plots."""
