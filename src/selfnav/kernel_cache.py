"""numba's on-disk cache, in a folder named after the kernels' sources.

numba checks a cached ``@njit(cache=True)`` function against its own file only, yet the
kernels it calls from other modules, and the globals it imports (numba freezes them as
constants), are compiled into its cache entry: an edit to those leaves a checkout
running the old code. So, before any kernel module is imported, the package points
numba's cache at a folder named after a digest of every module that imports numba and
every selfnav module those import from: any edit to them starts a fresh cache, and the
previous folder of the same checkout is removed. A cache directory the user set
(``NUMBA_CACHE_DIR`` or numba's config file) wins.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
from pathlib import Path

import numba

#: The package whose kernels are cached.
PACKAGE = Path(__file__).resolve().parent
#: Folders in one cache root are ``numba-<digest>``; the others there are stale.
_PREFIX = "numba-"
# Module-level imports start a line; a literal start keeps the search fast.
_FROM_IMPORT = re.compile(rb"\nfrom (selfnav[\w.]*) import (\([^)]*\)|.*)")
_PLAIN_IMPORT = re.compile(rb"\nimport (selfnav[\w.]*)")


def _package_modules(package: Path) -> dict[str, Path]:
    """The package's modules by dotted name (``selfnav.sim.lidar``), not looking inside
    ``__pycache__`` (the cache)."""
    modules = {}
    for folder, subfolders, names in os.walk(package):
        subfolders[:] = [s for s in subfolders if s != "__pycache__"]
        parts = ("selfnav", *Path(folder).relative_to(package).parts)
        for name in names:
            if name.endswith(".py"):
                stem = name.removesuffix(".py")
                module = parts if stem == "__init__" else (*parts, stem)
                modules[".".join(module)] = Path(folder, name)
    return modules


def _imported_modules(source: bytes) -> set[str]:
    """The names ``source`` imports from selfnav at module level, as possible modules."""
    modules = {m.decode() for m in _PLAIN_IMPORT.findall(source)}
    for module, names in _FROM_IMPORT.findall(source):
        modules.add(module.decode())
        # ``from selfnav.sim import lidar`` imports the submodule ``selfnav.sim.lidar``.
        modules.update(f"{module.decode()}.{n}" for n in re.findall(r"\w+", names.decode()))
    return modules


def _kernel_sources(package: Path) -> dict[Path, bytes]:
    """The files whose bytes can reach compiled code, with their bytes: the modules
    that import numba and the package's modules they import from."""
    modules = _package_modules(package)
    sources = {path: path.read_bytes() for path in modules.values()}
    found = set()
    for path, source in sources.items():
        if b"\nfrom numba" in source or b"\nimport numba" in source:
            found.add(path)
            found.update(modules[m] for m in _imported_modules(source) if m in modules)
    return {path: sources[path] for path in sorted(found)}


def kernel_sources(package: Path = PACKAGE) -> list[Path]:
    """The files whose bytes :func:`kernel_digest` covers, sorted."""
    return list(_kernel_sources(package))


def kernel_digest(package: Path = PACKAGE) -> str:
    """A digest of the kernel sources' names and bytes: it changes with any of them."""
    digest = hashlib.sha256()
    for path, source in _kernel_sources(package).items():
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + source + b"\0")
    return digest.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def cache_roots(package: Path = PACKAGE) -> tuple[Path, Path]:
    """Where a checkout's cache folders may live, in numba's own order: beside the
    sources, else (a read-only install) in the user's cache, one root per install."""
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    install = hashlib.sha1(str(package).encode()).hexdigest()[:16]
    return package / "__pycache__", user / "selfnav" / f"kernels-{install}"


def kernel_cache_folder(package: Path = PACKAGE) -> Path | None:
    """The first writable folder for these sources' digest (None: none is), once the
    stale folders beside it are removed."""
    name = _PREFIX + kernel_digest(package)
    for root in cache_roots(package):
        folder = root / name
        fresh = not folder.is_dir()
        if not _writable(folder):
            continue
        if fresh:
            for stale in root.glob(_PREFIX + "*"):
                if stale != folder:
                    shutil.rmtree(stale, ignore_errors=True)
        return folder
    return None


def _use_kernel_cache() -> Path | None:
    if numba.config.CACHE_DIR:
        return None
    folder = kernel_cache_folder()
    if folder is not None:
        numba.config.CACHE_DIR = str(folder)
    return folder


#: This process's cache folder (None: the user chose one, or nowhere is writable).
CACHE_FOLDER = _use_kernel_cache()
