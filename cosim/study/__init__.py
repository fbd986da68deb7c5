"""Studies: scenarios, the runner, parallel runs on Dask, sweeps, reproduce."""
