"""Shared fixtures. Nothing here reaches the network: rerun's analytics are switched off once."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# rerun switches its analytics off where CI is set (unless FORCE_RERUN_ANALYTICS is)
os.environ["CI"] = "1"
os.environ.pop("FORCE_RERUN_ANALYTICS", None)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def pytest_configure(config):
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if rerun:
        subprocess.run(
            [rerun, "analytics", "disable"], capture_output=True, check=False, timeout=60
        )


def exact(message: str) -> str:
    """A ``pytest.raises(match=...)`` pattern that matches ``message`` whole and nothing else."""
    import re

    return "^" + re.escape(message) + "$"


def rerun_cli() -> Path:
    """The ``rerun`` console script next to the interpreter, else the binary it wraps."""
    import rerun_cli as package

    script = Path(sys.executable).with_name("rerun")
    return script if script.is_file() else Path(package.__file__).with_name("rerun")


def rrd_verify(path: Path) -> None:
    """Assert that ``rerun rrd verify`` accepts the recording at ``path``."""
    cli = rerun_cli()
    assert cli.is_file(), "rerun-sdk ships the rerun CLI"
    proc = subprocess.run(
        [str(cli), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "CI": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    # verify also exits 0 on a file it does not recognise ("0 files verified").
    assert "1 file verified without error" in proc.stderr + proc.stdout


@pytest.fixture(scope="session")
def paper_hexagon():
    """The paper's crystal: 11 steel beads per edge, struck at the middle of the top edge."""
    from granplug.app.scenario import scenario_from_dict

    return scenario_from_dict(hexagon_dict(11))


def hexagon_toml(
    size: int,
    *,
    v0: float | str = 0.4,
    t_end: float = 2e-5,
    save_every: float = 1e-6,
    observers: tuple[dict, ...] = (),
    more: str = "",
) -> str:
    """A scenario file: the hexagon of ``size`` struck on its top edge at ``v0`` (m/s), run to
    ``t_end`` saving every ``save_every`` (s), with one ``[[observers]]`` table per dict of
    ``observers``, then the text ``more`` (a ``[sweep]`` table, say)."""
    tables = [
        f'[basin]\nshape = "hexagon"\nsize = {size}',
        f'[[strikers]]\nkind = "single"\nedge = "top"\nv0 = {v0}',
        f"[run]\nt_end = {t_end}\nsave_every = {save_every}",
    ]
    for table in observers:
        keys = "".join(f"\n{k} = {json.dumps(v)}" for k, v in table.items())
        tables.append(f"[[observers]]{keys}")
    return "\n".join(tables) + "\n" + more


def hexagon_dict(size: int, v0: float = 0.4, t_end: float = 2e-3, **run) -> dict:
    return {
        "basin": {"shape": "hexagon", "size": size},
        "strikers": [{"kind": "single", "edge": "top", "v0": v0}],
        "run": {"t_end": t_end, **run},
    }


@pytest.fixture
def faulty(monkeypatch):
    """The plugin manager, with the faulty observer registered (for the CLI too)."""
    from faulty_plugin import FaultyPlugin

    import granplug.app.plugins as plugins

    pl = plugins.Plugins()
    pl.add(FaultyPlugin(), name="faulty-plugin", distribution="test-faulty")
    monkeypatch.setattr(plugins, "_PLUGINS", pl)
    return pl


def tmpfs(folder: Path, options: str):
    """Mount a tmpfs at ``folder`` for a test (root can mount one here; else skip, saying why),
    and unmount it afterwards."""
    folder.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


@pytest.fixture
def read_only(tmp_path):
    """A read-only file system (a tmpfs mounted ro): denied even to root."""
    yield from tmpfs(tmp_path / "ro", "size=1m,ro")
