"""Reproduce the paper: config, runs, statistics, figures and the report."""
