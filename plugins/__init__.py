"""granplug's built-in plugins, registered through the same hooks a third-party package uses.

Each module is one basin, law, striker kind, observer or solver (LAMMPS keeps one file per pair
style). :data:`granplug.app.plugins.DEFAULT_PLUGINS` lists the modules the plugin manager loads.
"""
