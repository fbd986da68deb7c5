"""Lowest layer: what every other layer may use -- errors, units, the model catalogue, ecos's loader."""
