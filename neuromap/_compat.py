"""Make lava-nc 0.10.0 importable on Python 3.11+ (it declares Python < 3.11).

The one incompatibility (measured, docs/design.md sec. 4): ``lava/magma/compiler/var_model.py`` uses
a dataclass *instance* as a dataclass field default, which Python 3.11 rejects ("mutable default
... use default_factory"). On 3.11+ :func:`patch_lava` rewrites those defaults to
``field(default_factory=...)`` in the source before lava is imported. On 3.10 it does nothing.
Import ``neuromap._compat`` before ``lava`` (every neuromap module touching Lava does).
"""
from __future__ import annotations

import sys

NEEDED = sys.version_info >= (3, 11)
_patched = False


def _rewrite(source: str) -> str:
    """Replace ``name: T = T()``-style dataclass-instance defaults in var_model.py by factories."""
    import re

    # lava's form: "    x: ByteEncoder = ByteEncoder()" inside a @dataclass
    pattern = re.compile(r"^(\s+\w+\s*:\s*[\w\[\], .]+?)\s*=\s*(\w+)\(\)\s*$", re.M)
    return pattern.sub(lambda m: f'{m.group(1)} = __import__("dataclasses").field(default_factory={m.group(2)})',
                       source)


def patch_lava() -> bool:
    """Install the fix if needed; return True when a patch is active."""
    global _patched
    if not NEEDED or _patched:
        return _patched
    import importlib.abc
    import importlib.machinery
    import importlib.util

    target = "lava.magma.compiler.var_model"

    class _Finder(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target_mod=None):
            if name != target:
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, path)
            if spec is None or spec.origin is None:
                return None
            src = open(spec.origin, encoding="utf-8").read()
            fixed = _rewrite(src)

            class _Loader(importlib.abc.SourceLoader):
                def get_filename(self, fullname):
                    return spec.origin

                def get_data(self, p):
                    return fixed.encode() if p == spec.origin else open(p, "rb").read()

            return importlib.util.spec_from_file_location(name, spec.origin, loader=_Loader())

    sys.meta_path.insert(0, _Finder())
    _patched = True
    return True


patch_lava()
