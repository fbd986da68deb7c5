"""What runs inside a Python FMU: variable layout, lazy evaluation, the pythonfmu workarounds,
the FMI 2.0 and 3.0 slaves. Imports nothing of cosim but itself (an FMU carries only this folder).

Keep this file import-free: FMUs import ``cosim.adapter.*`` from their resources folder."""
