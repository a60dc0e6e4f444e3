"""numba's cache folder follows the kernels' sources, so an edit never runs stale code.

Each test works on a copy of the package: the folder choice is made when the package is
imported, so what kernels see is checked in a fresh interpreter on that copy.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import selfnav
from selfnav.kernel_cache import cache_roots, kernel_cache_folder, kernel_digest, kernel_sources

PACKAGE = Path(selfnav.__file__).resolve().parent


@pytest.fixture
def package(tmp_path: Path) -> Path:
    """A copy of the selfnav sources, without their caches."""
    copy = tmp_path / "src" / "selfnav"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def touch_up(path: Path) -> None:
    path.write_text(path.read_text() + "\n# edited\n")


def run_on(package: Path, code: str, **env: str) -> dict:
    """``code``'s last printed line, as JSON, run by a fresh interpreter on ``package``."""
    environ = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    environ.update(PYTHONPATH=str(package.parent), **env)
    done = subprocess.run(
        [sys.executable, "-c", code], env=environ, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout.splitlines()[-1])


WHERE = """
import json, selfnav.kernel_cache as k, selfnav.sim.collision as c
print(json.dumps([str(k.CACHE_FOLDER), c.clearance.stats.cache_path]))
"""


def test_the_digest_follows_kernels_and_the_modules_they_import_from(package: Path) -> None:
    sources = {p.relative_to(package).as_posix() for p in kernel_sources(package)}
    # Kernels, and constants a kernel imports from a module without kernels (BN_EPS).
    assert {"sim/collision.py", "sim/geometry.py", "model/fused.py", "model/spec.py"} <= sources
    assert not any(s.startswith(("cli/", "reproduce/", "viz/")) for s in sources)
    before = kernel_digest(package)
    touch_up(package / "cli" / "args.py")
    assert kernel_digest(package) == before
    for edited in ("sim/geometry.py", "model/spec.py"):
        touch_up(package / edited)
        assert kernel_digest(package) != before
        before = kernel_digest(package)


def test_kernels_cache_in_the_folder_of_their_digest(package: Path) -> None:
    folder, kernel_cache = run_on(package, WHERE)
    assert Path(folder) == package / "__pycache__" / f"numba-{kernel_digest(package)}"
    assert Path(kernel_cache).parent == Path(folder)


def test_a_cache_directory_the_user_set_wins(package: Path, tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    folder, kernel_cache = run_on(package, WHERE, NUMBA_CACHE_DIR=str(mine))
    assert folder == "None"
    assert Path(kernel_cache).parent == mine
    assert not list(package.glob("__pycache__/numba-*"))


def test_a_new_digest_replaces_the_checkouts_old_folder(package: Path) -> None:
    old = kernel_cache_folder(package)
    assert old is not None and old.is_dir()
    (old / "kernel.nbi").write_bytes(b"")
    keep = package / "__pycache__" / "kernel_cache.cpython-311.pyc"
    keep.write_bytes(b"")
    assert kernel_cache_folder(package) == old and (old / "kernel.nbi").exists()
    touch_up(package / "sim" / "geometry.py")
    new = kernel_cache_folder(package)
    assert new is not None and new != old and new.is_dir()
    assert not old.exists() and keep.exists()


def test_a_read_only_install_caches_in_the_users_cache(
    package: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A file where the in-tree folder would go: unwritable even for root, as
    # site-packages is for a user.
    (package / "__pycache__").write_bytes(b"")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    folder = kernel_cache_folder(package)
    user_root = cache_roots(package)[1]
    assert user_root.is_relative_to(tmp_path / "xdg")
    assert folder == user_root / f"numba-{kernel_digest(package)}" and folder.is_dir()
    # Installs in two places keep two roots, so neither prunes the other's folder.
    assert cache_roots(tmp_path / "elsewhere")[1] != user_root


EDGE = """
import json, numpy as np, selfnav.sim.collision as c
square = np.array([[[1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0, 1.0]]])
print(json.dumps(c.clearance(0.0, 0.0, square, np.array([[2.0, 0.0]]), np.array([1.5]))))
"""


def test_an_edit_to_a_called_kernel_reaches_its_cached_caller(package: Path) -> None:
    # clearance (sim/collision.py) compiles in point_polygon_distance (sim/geometry.py).
    assert run_on(package, EDGE) == 1.0
    geometry = package / "sim" / "geometry.py"
    text = geometry.read_text()
    assert "return 0.0 if inside else best\n" in text
    geometry.write_text(text.replace("else best\n", "else best + 1.0\n"))
    assert run_on(package, EDGE) == 2.0
