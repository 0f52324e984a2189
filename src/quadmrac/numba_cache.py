"""Numba's disk cache, made to see the package's imports.

Numba keeps a compiled function on disk and reuses it while the file that defines it is
unchanged. It does not look at the files that function depends on: a law in ``control/mrac.py``
that reads a constant of ``control/hedging.py``, or calls one of its compiled functions, has the
old value or the old code frozen into its cached machine code, and a later edit of
``hedging.py`` alone is not seen (Numba's documentation: "Cache invalidation", changes in other
files are not detected). Flights would silently fly the code of before the edit.

Every module of the package takes ``njit`` (and ``prange``) from here. Importing this module
puts :class:`PackageLocator` first in Numba's list of cache locators. For a function defined
in a file inside the package, the locator keeps the place Numba would have chosen
(``NUMBA_CACHE_DIR``, the ``__pycache__`` beside the file, or the user-wide cache) and only
replaces the freshness stamp: a digest of the contents of the file and of every package module
it imports, directly or through others (``import``/``from ... import``, relative or absolute,
at module level or inside a function). Any edit that can change a function's compiled code
gives it a new stamp, and Numba compiles it again. Files outside the package keep Numba's own
stamp. A user's ``NUMBA_CACHE_LOCATOR_CLASSES`` replaces Numba's list and this locator with it.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import warnings
from pathlib import Path

from numba import njit, prange
from numba.core import caching, config

__all__ = ["njit", "prange", "PackageLocator", "cache_folder", "dependencies", "source_stamp"]

PACKAGE = Path(__file__).resolve().parent
# Numba's base of cache implementations, whose class attribute lists the locators to try
# (``CacheImpl`` from 0.59, the pyproject's lower bound, to 0.68 at least, whose locators
# changed names: none is named here; ``_CacheImpl``: a fallback for a rename)
_IMPL = getattr(caching, "CacheImpl", None) or caching._CacheImpl


def _module_file(root: Path, parts: list[str]) -> Path | None:
    """The file of the module ``parts`` under ``root``'s parent (``[root.name, ...]``)."""
    base = root.parent.joinpath(*parts)
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


# ``from X import names`` (names in parentheses may span lines; ``*``: X itself) and
# ``import X as Y, Z``: read with regular expressions, not parsed (a process reads about 50
# files for its stamps; parsing them cost 0.3-1 s of start-up), once the comments are dropped
# (a backslash in a comment continues nothing) and the backslash continuations joined; a
# statement may follow another after ``;``. An import written in a docstring counts too: a
# recompile too many, never one too few.
_CONTINUATION = re.compile(r"\\\r?\n")
_COMMENT = re.compile(r"#[^\n]*")
_FROM = re.compile(r"(?:^|;)[ \t]*from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]*(\([^)]*\)|[^\n;]*)",
                   re.M)
_IMPORT = re.compile(r"(?:^|;)[ \t]*import[ \t]+([^\n;]*)", re.M)
_ALIAS = re.compile(r"\bas[ \t]+\w+")


@functools.lru_cache(maxsize=None)
def _imports(path: Path, root: Path, stamp: tuple) -> frozenset:
    """The files under ``root`` that the module at ``path`` imports, at module level or in a
    function (``stamp``: its size and mtime, so that an edited file is read again)."""
    text = _CONTINUATION.sub(" ", _COMMENT.sub("", path.read_text(encoding="utf-8")))
    # the package the module sits in (for a package's __init__.py: that package)
    package = list(path.relative_to(root.parent).parts[:-1])
    mods = [name.split(".") for m in _IMPORT.finditer(text)
            for name in (_ALIAS.sub("", part).strip() for part in m.group(1).split(","))
            if re.fullmatch(r"[\w.]+", name)]
    for m in _FROM.finditer(text):
        spec = m.group(1)
        level = len(spec) - len(spec.lstrip("."))
        base = package[:len(package) - (level - 1)] if level else []
        mod = base + [p for p in spec.lstrip(".").split(".") if p]
        if not mod or mod[0] != root.name:
            continue  # not the package's: no file of it to look for
        target = _module_file(root, mod)
        if target is not None and target.name != "__init__.py":
            mods.append(mod)  # a module's names are not submodules: no file to look for
            continue
        names = _ALIAS.sub("", m.group(2))
        if "*" in names:
            mods.append(mod)
        for name in re.findall(r"[A-Za-z_]\w*", names):
            # ``from pkg import sub``: the submodule when it is one, else pkg itself
            mods.append(mod + [name] if _module_file(root, mod + [name]) else mod)
    out = set()
    for mod in mods:
        found = _module_file(root, mod) if mod and mod[0] == root.name else None
        if found is not None:
            out.add(found)
    out.discard(path)
    return frozenset(out)


def _stat(path: Path) -> tuple:
    st = os.stat(path)
    return st.st_size, st.st_mtime_ns


def dependencies(path, root=PACKAGE) -> list[Path]:
    """``path`` and every module under ``root`` it imports, directly or through others,
    sorted."""
    path, root = Path(path).resolve(), Path(root).resolve()
    seen, todo = {path}, [path]
    while todo:
        current = todo.pop()
        for dep in _imports(current, root, _stat(current)):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return sorted(seen)


@functools.lru_cache(maxsize=None)
def _file_digest(path: Path, stamp: tuple) -> bytes:
    return hashlib.sha256(path.read_bytes()).digest()


def source_stamp(path, root=PACKAGE) -> str:
    """The digest of the contents of ``path`` and of every module under ``root`` it imports."""
    root = Path(root).resolve()
    h = hashlib.sha256()
    for dep in dependencies(path, root):
        h.update(str(dep.relative_to(root.parent)).encode())
        h.update(_file_digest(dep, _stat(dep)))
    return h.hexdigest()


def _numba_locators() -> list:
    return [c for c in _IMPL._locator_classes if not issubclass(c, PackageLocator)]


class PackageLocator(caching._CacheLocator):
    """Numba's cache locator for the package's files: Numba's own place, the stamp of
    :func:`source_stamp`."""

    root = PACKAGE

    def __init__(self, inner, py_file):
        self._inner = inner
        self._py_file = py_file

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            path = Path(py_file).resolve()
        except (OSError, RuntimeError):
            return None
        if cls.root not in path.parents or not path.is_file():
            return None
        for locator_class in _numba_locators():
            inner = locator_class.from_function(py_func, py_file)
            if inner is not None:
                return cls(inner, py_file)
        return None

    def ensure_cache_path(self):
        self._inner.ensure_cache_path()

    def get_cache_path(self):
        return self._inner.get_cache_path()

    def get_disambiguator(self):
        return self._inner.get_disambiguator()

    def get_source_stamp(self):
        return source_stamp(self._py_file, self.root)


def cache_folder(path) -> str | None:
    """The folder Numba caches the functions of the source file ``path`` in (None: nowhere
    writable)."""
    def _probe():  # Numba's locators read a function only for its first line number
        pass
    for locator_class in _numba_locators():
        locator = locator_class.from_function(_probe, str(path))
        if locator is not None:
            return locator.get_cache_path()
    return None


def install(locator=PackageLocator) -> None:
    """Put ``locator`` first in Numba's cache locators (once). Warns when the user's
    ``NUMBA_CACHE_LOCATOR_CLASSES`` replaces Numba's list (and with it this locator)."""
    classes = _IMPL._locator_classes
    if locator not in classes:
        classes.insert(0, locator)
    if getattr(config, "CACHE_LOCATOR_CLASSES", None):
        warnings.warn("quadmrac: NUMBA_CACHE_LOCATOR_CLASSES is set, so the package's cache "
                      "locator is not used: a cached compiled function is not compiled again "
                      "when only a module it imports was edited (quadmrac/numba_cache.py)",
                      RuntimeWarning, stacklevel=2)


install()
