"""Pure computations on results: metrics of tracked signals, claims over metric tables."""
