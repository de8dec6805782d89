"""Build hook: the mock vehicle's per-frame modules compiled by mypyc (optional, pure Python otherwise).

Everything else about the project is declared in ``pyproject.toml``. ``pip install .``
(or ``-e .``, or ``python setup.py build_ext --inplace`` after editing one of them)
compiles :data:`NATIVE_MODULES` into one mypyc group, about three times faster per
simulated frame than the same modules interpreted (``bench/sitl_rtf.py``). The
compiled and the interpreted modules compute the same thing (a test compares their
trajectories); compilation is an optimisation, never a requirement:

* ``HOMOLIFT_PURE_PYTHON=1`` at install time skips it;
* without mypyc or a C compiler the build warns and installs pure Python.

Next to the compiled modules the build writes ``sitl_mock/_native.json``: the
modules and the SHA-256 of each source as compiled. :mod:`sitl_mock.native` checks
it when ``sitl_mock`` is imported and runs the whole group from source when any of
those sources has changed since (a stale build is never loaded).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
from pathlib import Path

from setuptools import Distribution, Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent

#: The modules the vehicle runs every mocap frame (physics, control, quaternions,
#: the NatNet emitter), compiled together: they call one another natively. (The Makefile's
#: native rule takes its prerequisites from the ``sitl_mock/*.py`` paths in this file.)
NATIVE_MODULES = ("sitl_mock/geometry.py", "sitl_mock/physics.py", "sitl_mock/control.py", "sitl_mock/natnet.py")
#: The group's shared library, inside the package (``sitl_mock/_native__mypyc...so``).
GROUP = "sitl_mock._native"
MANIFEST = "sitl_mock/_native.json"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _pure_requested() -> bool:
    return os.environ.get("HOMOLIFT_PURE_PYTHON", "") == "1"


def _warn_pure(why: str) -> None:
    print(f"homolift: WARNING: sitl_mock not compiled ({why}); it runs as pure Python, "
          "about three times slower per simulated frame", file=sys.stderr)


class NativeDistribution(Distribution):  # type: ignore[misc]  # setuptools ships no types here
    """A distribution with extension modules, generated when ``build_ext`` is configured (not at every setup.py call)."""

    def has_ext_modules(self) -> bool:
        return not _pure_requested()


class BuildNative(build_ext):  # type: ignore[misc]
    """``build_ext`` that generates the mypyc group, builds it, and records what it compiled.

    Any failure (no mypyc, a mypyc error, no C compiler) leaves nothing compiled
    behind and the package pure Python, with a warning.
    """

    extensions: list[Extension]  # set by build_ext.finalize_options
    _generated: list[Extension] | None = None  # once per process (pip's metadata steps finalize build_ext too)

    def finalize_options(self) -> None:
        # setuptools derives each extension's build settings here, so the C is generated here
        if not _pure_requested() and not self.distribution.ext_modules:
            if BuildNative._generated is None:
                BuildNative._generated = _generate()
            self.distribution.ext_modules = list(BuildNative._generated)
        super().finalize_options()

    def run(self) -> None:
        if _pure_requested():
            print("homolift: HOMOLIFT_PURE_PYTHON=1, sitl_mock stays pure Python", file=sys.stderr)
            return
        extensions: list[Extension] = self.extensions
        if not extensions:
            return
        hashes = {p: _sha256(ROOT / p) for p in NATIVE_MODULES}
        try:
            super().run()
        except Exception as exc:  # a C compiler missing or failing: the interpreted modules serve
            for ext in extensions:
                Path(self.get_ext_fullpath(ext.name)).unlink(missing_ok=True)
            self.extensions = []
            _warn_pure(f"{type(exc).__name__}: {exc}")
            return
        manifest = {
            "group": GROUP,
            "modules": {p.removesuffix(".py").replace("/", "."): h for p, h in hashes.items()},
            "python": platform.python_version(),
            "mypy": _mypy_version(),
        }
        self._manifest_path().write_text(json.dumps(manifest, indent=1) + "\n")

    def _manifest_path(self) -> Path:
        return Path(self.get_ext_fullpath("sitl_mock.physics")).parent / Path(MANIFEST).name

    def get_outputs(self) -> list[str]:
        outputs = list(super().get_outputs())
        if self.extensions:
            outputs.append(str(self._manifest_path()))
        return outputs


def _generate() -> list[Extension]:
    """The group's extensions (mypyc generates their C), or none, with a warning, if mypyc cannot."""
    try:
        from mypyc.build import mypycify

        # no config file: pyproject's [tool.mypy] checks the whole project, this compiles four modules
        options = ["--config-file", "", "--ignore-missing-imports", "--python-version", "3.11"]
        return list(mypycify([*options, *NATIVE_MODULES], opt_level="3", group_name=GROUP))
    except (Exception, SystemExit) as exc:  # mypyc reports type errors by exiting
        _warn_pure(f"{type(exc).__name__}: {exc}")
        return []


def _mypy_version() -> str:
    try:
        from mypy.version import __version__
    except ImportError:
        return "unknown"
    return __version__


setup(distclass=NativeDistribution, cmdclass={"build_ext": BuildNative})
