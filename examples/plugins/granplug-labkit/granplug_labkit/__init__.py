"""granplug-labkit: an example third-party granplug plugin package for the open model."""
