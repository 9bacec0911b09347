"""The application layer: scenarios, the plugin manager, runs, sweeps, output files, the CLI.

It reads a scenario, finds its basin, laws, strikers, observers and solver among the plugins,
builds the crystal (:mod:`granplug.physics`), integrates it (:mod:`granplug.ode`) and writes
what the run produced. See ``docs/architecture.md``.
"""
