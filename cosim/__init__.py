"""Everything that knows about FMI, files and users: export, system, master, results, CLI.

Kept free of imports: FMUs carry ``cosim.adapter.fmi2`` and import this package.
"""
