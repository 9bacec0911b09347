"""Built-in basins."""
