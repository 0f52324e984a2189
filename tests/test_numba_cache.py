"""The package's Numba cache sees edits of the modules a compiled function imports
(quadmrac/numba_cache.py): Numba alone keeps the old constant frozen in the cached code."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from quadmrac import numba_cache
from quadmrac.numba_cache import PACKAGE, dependencies, source_stamp


def _rel(paths):
    return {str(p.relative_to(PACKAGE)) for p in paths}


def test_a_law_depends_on_the_modules_it_imports_and_the_plant_on_no_law():
    mrac = _rel(dependencies(PACKAGE / "control" / "mrac.py"))
    assert {"control/mrac.py", "control/hedging.py", "model/plant.py", "numba_cache.py"} <= mrac
    plant = _rel(dependencies(PACKAGE / "model" / "plant.py"))
    assert not any(p.startswith(("control/", "sim/", "sensing/")) for p in plant)
    assert "model/params.py" in plant


def _package(tmp_path: Path, constant: int) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "a.py").write_text(textwrap.dedent("""\
        from numba import njit
        from ..b import C

        @njit(cache=True)
        def f():
            return C
        """))
    (pkg / "b.py").write_text(f"C = {constant}\n")
    (pkg / "c.py").write_text("D = 1\n")
    return pkg


def test_the_stamp_follows_the_imported_files_contents(tmp_path):
    pkg = _package(tmp_path, 1)
    a = pkg / "sub" / "a.py"
    assert {p.name for p in dependencies(a, pkg)} == {"a.py", "b.py"}
    before = source_stamp(a, pkg)
    (pkg / "c.py").write_text("D = 2\n")              # a file a.py does not import
    assert source_stamp(a, pkg) == before
    (pkg / "b.py").write_text("C = 2\n")
    assert source_stamp(a, pkg) != before
    (pkg / "b.py").write_text("C = 1\n")              # the contents count, not the time
    assert source_stamp(a, pkg) == before


def test_every_form_of_import_is_a_dependency(tmp_path):
    """Aliases in a list, ``*``, a backslash continuation, a comment with parentheses inside
    parenthesised names, a statement after ``;``, relative levels, imports in a function."""
    pkg = _package(tmp_path, 1)
    (pkg / "deep" / "er").mkdir(parents=True)
    for f in ("deep/__init__.py", "deep/er/__init__.py", "deep/er/x.py", "d.py", "e.py",
              "f.py", "g.py", "h.py", "i.py", "j.py", "k.py", "sub/s1.py", "sub/s2.py",
              "unused.py"):
        (pkg / f).write_text("")
    (pkg / "sub" / "m.py").write_text(textwrap.dedent("""\
        from .. import b
        from ..c import (
            C1,  # a comment (with parentheses)
            C2 as c2,
        )
        import pkg.d as dd, pkg.e as ee
        from . import s1, s2 as t
        def f():
            from ..deep.er import x
            import pkg.f
        from ..g import *
        from pkg import h \\
            , i
        y = 0  # a comment that ends in a backslash continues nothing \\
        v = 1; from pkg import j
        from pkg import (unused_name,  # (k)
                         k)
        """))
    deps = {str(p.relative_to(pkg)) for p in dependencies(pkg / "sub" / "m.py", pkg)}
    assert deps == {"sub/m.py", "b.py", "c.py", "d.py", "e.py", "sub/s1.py", "sub/s2.py",
                    "deep/er/x.py", "f.py", "g.py", "h.py", "i.py", "j.py", "k.py",
                    "__init__.py"}  # (``unused_name``: an attribute of pkg, its __init__)


RUN = """\
import sys
from pathlib import Path
sys.path.insert(0, {root!r})
if {install}:
    from quadmrac.numba_cache import PackageLocator, install
    class Locator(PackageLocator):
        root = Path({root!r}).resolve() / "pkg"
    install(Locator)
from pkg.sub.a import f
print(f())
"""


def _fly(tmp_path, install: bool) -> int:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / f"cache-{install}")}
    out = subprocess.run([sys.executable, "-c", RUN.format(root=str(tmp_path), install=install)],
                         env=env, capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


def test_an_edit_of_an_imported_constant_is_compiled_again(tmp_path):
    _package(tmp_path, 1)
    assert _fly(tmp_path, True) == 1 and _fly(tmp_path, False) == 1   # both caches written
    (tmp_path / "pkg" / "b.py").write_text("C = 2\n")
    assert _fly(tmp_path, False) == 1      # Numba alone: the cached code keeps C = 1
    assert _fly(tmp_path, True) == 2       # the package's locator: compiled again


def test_the_locator_is_first_and_keeps_numbas_places():
    classes = numba_cache._IMPL._locator_classes
    assert classes[0] is numba_cache.PackageLocator
    assert len([c for c in classes if c is numba_cache.PackageLocator]) == 1
    from quadmrac.model import plant
    impl = plant.derivative_into._cache._impl
    assert isinstance(impl.locator, numba_cache.PackageLocator)
    assert impl.locator.get_cache_path() == impl.locator._inner.get_cache_path()


def test_kernels_named_for_another_package_version_are_deleted(tmp_path):
    from quadmrac.sim import loop
    now = loop._package_digest()
    old = "0123abcd" if now != "0123abcd" else "4567cdef"
    names = [f"loop._fly_mrac_rnnstr_0123456789ab_{now}-251.py311.nbi",
             f"loop._fly_mrac_rnnstr_0123456789ab_{now}-251.py311.1.nbc",
             f"loop._fly_mrac_rnnstr_0123456789ab_{old}-251.py311.nbi",
             f"loop._fly_batch_mrac_rnnstr_0123456789ab_{old}-260.py311.2.nbc",
             f"step._command_lqr_0123456789ab_{old}-90.py311.nbi",
             "plant.derivative_into-120.py311.nbi",          # not a specialised kernel
             "loop._fly_lqr_0123456789ab-251.py311.nbi"]     # the naming before the digest
    for n in names:
        (tmp_path / n).write_bytes(b"")
    assert loop.prune_stale([str(tmp_path)]) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([names[0], names[1], names[5]])
    # a folder that is not there (deleted by another process meanwhile) or not a folder
    assert loop.prune_stale([str(tmp_path / "gone"), str(tmp_path / names[0]), None]) == 0


def test_a_kernel_name_carries_the_package_digest():
    from quadmrac.sim import loop
    name, cacheable = loop.cache_name("_fly", None, None, {})
    assert cacheable and name.endswith("_" + loop._package_digest())
    assert loop._KERNEL_FILE.match(f"loop.{name}-1.py311.nbi")


def test_a_users_locator_list_is_warned_of(monkeypatch):
    import pytest
    from numba.core import config
    monkeypatch.setattr(config, "CACHE_LOCATOR_CLASSES", "InTreeCacheLocator", raising=False)
    with pytest.warns(RuntimeWarning, match="NUMBA_CACHE_LOCATOR_CLASSES is set"):
        numba_cache.install()
    assert numba_cache._IMPL._locator_classes.count(numba_cache.PackageLocator) == 1
