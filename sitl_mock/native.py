"""Which of the mock's modules run compiled (mypyc), and a guard against a stale build.

``setup.py`` compiles the per-frame modules (physics, control, quaternions, the
NatNet emitter) as one mypyc group and records in ``sitl_mock/_native.json`` the
SHA-256 of each source it compiled. When ``sitl_mock`` is imported,
:func:`install_guard` compares those with the sources on disk: if any differs
(a module edited since the build) the whole group runs from source, with one
warning naming the modules, because compiled modules of a group call one another
directly and one stale member would go on serving the others. The same happens
for every module when ``SITL_MOCK_PURE_PYTHON=1`` is set (to debug, to profile
line by line, or to compare the two). Rebuild with ``make native`` or
``python setup.py build_ext --inplace``.

This module is never compiled itself.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

PACKAGE_DIR = Path(__file__).resolve().parent
MANIFEST_NAME = "_native.json"
PURE_ENV = "SITL_MOCK_PURE_PYTHON"


@dataclass(frozen=True)
class BuildStatus:
    """What the build manifest says against the sources on disk.

    ``modules``: the group's modules (dotted names) in the manifest; ``stale``:
    those whose source changed since (or is missing); ``compiled``: those with a
    compiled extension next to their source; ``error``: why the manifest could not
    be read (then nothing is trusted).
    """

    modules: tuple[str, ...] = ()
    stale: tuple[str, ...] = ()
    compiled: tuple[str, ...] = ()
    error: str | None = None

    @property
    def usable(self) -> bool:
        """True when the compiled group may be loaded: a readable manifest, nothing stale."""
        return self.error is None and bool(self.modules) and not self.stale


def _compiled_modules(package_dir: Path) -> set[str]:
    """The modules with a compiled extension in ``package_dir`` (the group's library aside)."""
    return {
        f"sitl_mock.{p.name.split('.', 1)[0]}"
        for suffix in importlib.machinery.EXTENSION_SUFFIXES
        for p in package_dir.glob(f"*{suffix}")
        if not p.name.startswith("_native__mypyc")
    }


def build_status(package_dir: Path = PACKAGE_DIR) -> BuildStatus:
    """Read ``package_dir/_native.json`` and compare its hashes with the sources there."""
    manifest = package_dir / MANIFEST_NAME
    if not manifest.exists():
        return BuildStatus()
    try:
        data = json.loads(manifest.read_text())
        hashes = data["modules"]
        if not isinstance(hashes, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in hashes.items()):
            raise ValueError("'modules' must map module names to SHA-256 strings")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return BuildStatus(error=f"{manifest}: {exc}")
    stale = []
    for name, digest in hashes.items():
        leaf = name.rsplit(".", 1)[-1]
        src = package_dir / f"{leaf}.py"
        try:
            if hashlib.sha256(src.read_bytes()).hexdigest() != digest:
                stale.append(name)
        except OSError:
            stale.append(name)
    extensions = _compiled_modules(package_dir)
    return BuildStatus(tuple(hashes), tuple(stale), tuple(n for n in hashes if n in extensions))


class _FromSource:
    """A meta path finder: the named modules as their ``.py`` sources, ahead of any compiled extension.

    (A plain class with ``find_spec``, which is all ``sys.meta_path`` asks for:
    ``importlib.abc`` would add 12 ms to every import of ``sitl_mock``.)
    """

    def __init__(self, names: frozenset[str], package_dir: Path) -> None:
        self.names = names
        self.package_dir = package_dir

    def find_spec(
        self, fullname: str, path: object = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.names:
            return None
        return importlib.util.spec_from_file_location(fullname, self.package_dir / f"{fullname.rsplit('.', 1)[-1]}.py")


def install_guard(package_dir: Path = PACKAGE_DIR) -> BuildStatus:
    """Make a stale, unrecorded or unwanted compiled group load from source (see the module docstring)."""
    status = build_status(package_dir)
    pure = os.environ.get(PURE_ENV, "") == "1"
    if status.usable and not pure:
        return status
    # every module with a compiled extension here: a build without its manifest is not trusted either
    names = set(status.modules) | _compiled_modules(package_dir)
    if not names:
        return status
    if not pure:
        if status.error is not None:
            why = status.error
        elif status.stale:
            why = f"{', '.join(status.stale)} changed since it was compiled"
        else:
            why = f"compiled modules without a build manifest ({MANIFEST_NAME})"
        warnings.warn(
            f"sitl_mock: {why}; running {', '.join(sorted(names))} from source "
            "(about three times slower; rebuild with `make native`)",
            RuntimeWarning,
            stacklevel=2,
        )
    if not any(isinstance(f, _FromSource) for f in sys.meta_path):
        sys.meta_path.insert(0, _FromSource(frozenset(names), package_dir))
    return status


def loaded_modes(names: tuple[str, ...] = ()) -> dict[str, str]:
    """``{module: "compiled" | "python"}`` for ``names`` (default: the compiled group), imported if need be."""
    wanted = names or build_status().modules  # no manifest, no names: nothing was compiled
    out: dict[str, str] = {}
    for name in wanted:
        mod = sys.modules.get(name)
        if mod is None:
            mod = importlib.import_module(name)
        origin = getattr(mod, "__file__", "") or ""
        out[name] = "python" if origin.endswith(".py") else "compiled"
    return out


__all__ = ["PURE_ENV", "BuildStatus", "build_status", "install_guard", "loaded_modes"]
