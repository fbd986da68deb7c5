"""Building FMUs: identity and paths, model descriptions, packaging, provenance (digests)."""
