"""Machinery shared by the CRL algorithms: safety rule, schedules, router, presets, evaluation."""
