"""Metrics, claims, plots, the report and the experiment matrix."""
