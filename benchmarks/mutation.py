"""A mutation check of the test suite: plant one-line bugs and see which the suite catches.

Each mutant is a one-line change to a copy of the working tree (the tracked files, as they are
now, copied to a temporary folder); the tests that guard that line run against the copy, with
``granplug`` and ``granplug_plugins`` imported from it (PYTHONPATH, ahead of the editable
install) and fresh numba and kernel caches. The tree itself is never modified. A mutant is
*caught* when at least one of its tests fails. The unmutated copy runs first: its tests must
pass, or no verdict means anything.

    .venv/bin/python benchmarks/mutation.py            # every mutant
    .venv/bin/python benchmarks/mutation.py hertz cli  # mutants whose name contains a word
    .venv/bin/python benchmarks/mutation.py --extra    # and the further ones

Prints a table (mutant, file, test files, how many of their tests fail, one of them) and
exits 1 if a mutant survives.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str  # relative to the repository
    old: str  # must occur exactly once in the file
    new: str
    tests: tuple[str, ...]  # pytest arguments, relative to the repository


MUTANTS = [
    Mutant(
        "Hertz exponent 1.5 -> 1.45",
        "plugins/laws/hertz.py",
        "    return k * delta * math.sqrt(delta)\n",
        "    return k * delta**1.45\n",
        ("tests/test_contact_forces.py", "tests/test_hexagon_physics.py"),
    ),
    Mutant(
        "wall B with the wrong radius (R/2)",
        "plugins/laws/wall_hertz.py",
        "* math.sqrt(r_bead)",
        "* math.sqrt(r_bead / 2)",
        ("tests/test_contact_forces.py", "tests/test_configurations.py"),
    ),
    Mutant(
        "freeze one step late (1e-8 m past the root)",
        "granplug/physics/system.py",
        "out[:] = np.where(p.inv_mass[dofs] > 0.0, u[dofs], 1.0)",
        "out[:] = np.where(p.inv_mass[dofs] > 0.0, u[dofs] + 1e-8, 1.0)",
        ("tests/test_interior.py", "tests/test_configurations.py"),
    ),
    Mutant(
        "front row off by one (t_10 read from row 9)",
        "granplug/physics/measures.py",
        "t10 = first_peak_time(t, row_max[:, FRONT_LAST_ROW - 1])",
        "t10 = first_peak_time(t, row_max[:, FRONT_LAST_ROW - 2])",
        ("tests/test_measures.py", "tests/test_hexagon_physics.py"),
    ),
    Mutant(
        "polycarbonate E off by 1%",
        "plugins/materials.py",
        "youngs_modulus=2.3e9",
        "youngs_modulus=2.323e9",
        ("tests/test_materials.py", "tests/test_configurations.py"),
    ),
    Mutant(
        "angled striker's sign flipped",
        "plugins/strikers/angled.py",
        "    return (c * v[0] + s * v[1], -s * v[0] + c * v[1])",
        "    return (c * v[0] - s * v[1], s * v[0] + c * v[1])",
        ("tests/test_strikers.py", "tests/test_configurations.py"),
    ),
    Mutant(
        "CLI --t-end ignored",
        "granplug/app/cli.py",
        '        out["run.t_end"] = args.t_end\n',
        "        pass\n",
        ("tests/test_cli.py",),
    ),
]
"""The seven of issue 16."""

EXTRA = [
    Mutant(
        "moving wall feels no reaction",
        "granplug/physics/_kernel_source.py",
        "            out[w] -= f\n",
        "            out[w] -= 0.0 * f\n",
        ("tests/test_contact_forces.py", "tests/test_configurations.py"),
    ),
    Mutant(
        "delayed striker placed without its parking offset",
        "granplug/physics/system.py",
        "integ.u[a : a + 2] = integ.u[b : b + 2] + park * eta",
        "integ.u[a : a + 2] = integ.u[b : b + 2]",
        ("tests/test_precompression.py", "tests/test_configurations.py"),
    ),
    Mutant(
        "precompression balance with √2 for √3",
        "granplug/physics/system.py",
        "target = np.sqrt(3.0) * self.pair_law.force(delta0, a)",
        "target = np.sqrt(2.0) * self.pair_law.force(delta0, a)",
        ("tests/test_precompression.py", "tests/test_configurations.py"),
    ),
    Mutant(
        "energy drift not restarted at events",
        "granplug/physics/measures.py",
        "    if t is None or not len(event_times):",
        "    if True:",
        ("tests/test_measures.py",),
    ),
    Mutant(
        "rows counted from 2 at the struck row",
        "granplug/physics/system.py",
        "return np.rint(rel / h).astype(_INT) + 1",
        "return np.rint(rel / h).astype(_INT) + 2",
        ("tests/test_measures.py", "tests/test_probes.py"),
    ),
    Mutant(
        "CLI --v0 ignored",
        "granplug/app/cli.py",
        '        overrides.update({f"strikers.{k}.v0": args.v0 for k in range(n)})\n',
        "        pass\n",
        ("tests/test_cli.py",),
    ),
    Mutant(
        "scipy event placed at the end of its step",
        "plugins/solvers/scipy_ivp.py",
        "t_r = brentq(gk, self.t_prev, self.t_cur, xtol=1e-15, rtol=1e-14)",
        "t_r = self.t_cur",
        ("tests/test_solvers.py", "tests/test_ode.py"),
    ),
    Mutant(
        "striker of the target's material made steel",
        "granplug/physics/system.py",
        "material=material or self.bead_materials[target],",
        "material=material or self.bead_materials[0],",
        ("tests/test_configurations.py", "tests/test_materials.py"),
    ),
    Mutant(
        "walls of the beads' material, not the walls'",
        "granplug/physics/system.py",
        "self.wall_law.coefficient(mats[b], g.radius, self.wall_material) for b in wall_bead",
        "self.wall_law.coefficient(mats[b], g.radius, mats[b]) for b in wall_bead",
        ("tests/test_configurations.py", "tests/test_materials.py"),
    ),
]
"""Further one-line bugs in what the new tests guard (``--extra``)."""


def copy_tree(dest: Path) -> None:
    """The tracked files of the working tree, as they are now, copied into ``dest``."""
    files = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True
    ).stdout.split(b"\0")
    for name in filter(None, files):
        src = ROOT / os.fsdecode(name)
        if src.is_file():
            target = dest / os.fsdecode(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)
    # the package names as installed: granplug_plugins is the plugins/ folder
    imports = dest / "_imports"
    imports.mkdir()
    (imports / "granplug").symlink_to(dest / "granplug")
    (imports / "granplug_plugins").symlink_to(dest / "plugins")


def apply(tree: Path, m: Mutant) -> None:
    path = tree / m.path
    text = path.read_text()
    if text.count(m.old) != 1:
        raise SystemExit(f"{m.name}: {m.old!r} occurs {text.count(m.old)} times in {m.path}")
    path.write_text(text.replace(m.old, m.new))


def run_tests(tree: Path, tests: tuple[str, ...]) -> tuple[bool, list[str], int, float]:
    """(passed, failing test ids, tests run, seconds) of ``tests`` run in ``tree``."""
    env = {
        **os.environ,
        "PYTHONPATH": str(tree / "_imports"),
        "NUMBA_CACHE_DIR": str(tree / "_numba-cache"),
        "GRANPLUG_CACHE_DIR": str(tree / "_granplug-cache"),
        "CI": "1",
    }
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfE", *tests],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
    )
    failed = [
        line.split()[1] for line in proc.stdout.splitlines() if line.startswith("FAILED ")
    ] + [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("ERROR ")]
    if proc.returncode not in (0, 1):
        failed.append(f"(pytest exit {proc.returncode}: {proc.stdout.strip().splitlines()[-1:]})")
    last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    ran = sum(int(n) for n, word in re.findall(r"(\d+) (passed|failed|error)", last))
    return proc.returncode == 0, failed, ran, time.perf_counter() - t0


def check_imports(tree: Path) -> None:
    """The copy's granplug is the one the tests import, not the editable install's."""
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import granplug, granplug_plugins.laws.hertz as h; "
            "print(granplug.__file__); print(h.__file__)",
        ],
        env={**os.environ, "PYTHONPATH": str(tree / "_imports")},
        cwd=tree,  # as the tests run: ``python -m pytest`` in the copy
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for f in out:
        if not f.startswith(str(tree)):
            raise SystemExit(f"the copy is not what is imported: {f}")


def main(words: list[str]) -> int:
    pool = MUTANTS + EXTRA if "--extra" in words else MUTANTS
    words = [w for w in words if w != "--extra"]
    chosen = [m for m in pool if not words or any(w.lower() in m.name.lower() for w in words)]
    rows = []
    with tempfile.TemporaryDirectory(prefix="granplug-mutation-") as tmp:
        base = Path(tmp) / "base"
        copy_tree(base)
        check_imports(base)
        all_tests = tuple(sorted({t for m in chosen for t in m.tests}))
        ok, failed, ran, secs = run_tests(base, all_tests)
        print(f"unmutated copy: {ran} tests, {'pass' if ok else 'FAIL'} ({secs:.0f} s) {failed}")
        if not ok:
            return 2
        for n, m in enumerate(chosen):
            tree = Path(tmp) / f"m{n}"
            copy_tree(tree)
            apply(tree, m)
            ok, failed, ran, secs = run_tests(tree, m.tests)
            rows.append((m, not ok, failed, ran, secs))
            verdict = f"caught by {len(failed)} of {ran}" if not ok else "SURVIVED"
            print(f"  {m.name}: {verdict} ({secs:.0f} s)", flush=True)
            shutil.rmtree(tree)
    print()
    print("| mutant | file | tests run | caught by | a failing test | s |")
    print("|---|---|---|---|---|---|")
    for m, caught, failed, ran, secs in rows:
        first = failed[0] if failed else ""
        print(
            f"| {m.name} | {m.path} | {', '.join(Path(t).name for t in m.tests)} | "
            f"{f'{len(failed)} of {ran}' if caught else '**not caught**'} | {first} | {secs:.0f} |"
        )
    return 0 if all(caught for _, caught, *_ in rows) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
