"""Outputs: evaluation reports, figures, videos and OpenSim export (files are written here and in the CLIs only)."""
