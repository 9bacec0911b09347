"""Built-in strikers."""
