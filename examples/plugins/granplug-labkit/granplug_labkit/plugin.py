"""The entry-point module: granplug imports it and calls its registration hooks."""

from __future__ import annotations
