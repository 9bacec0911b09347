"""granplug-labkit's own tests."""

from __future__ import annotations

from importlib import metadata


def test_the_package_is_installed_with_its_entry_point():
    eps = [ep for ep in metadata.entry_points(group="granplug") if ep.name == "labkit"]
    assert [ep.value for ep in eps] == ["granplug_labkit.plugin"]
