"""Formats: the scenario schema, SSP read and write, result files, atomic storage."""
