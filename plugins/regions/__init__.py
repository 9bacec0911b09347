"""Built-in material region shapes."""
