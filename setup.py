"""Build exolog's compiled kernels (exolog/_native/*.c) when exolog is installed.

Everything else about the package is in pyproject.toml. The library is a plain C
shared object that exolog loads with ctypes (exolog/_native/__init__.py says why C
built here instead of a JIT). ``optional=True``: without a C compiler the install
still succeeds and every kernel runs its Python tier, the same numbers more slowly.
``-ffp-contract=off`` forbids fused multiply-add, which would round differently from
the Python tier. In a checkout, ``python setup.py build_ext --inplace`` builds it
beside the sources.
"""

import runpy
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
NATIVE = HERE / "exolog" / "_native"
digest = runpy.run_path(str(NATIVE / "digest.py"))


class BuildPyWithSchemas(build_py):
    """Also copy the top-level ``schemas/`` into the package (``exolog/schemas``)."""

    def run(self) -> None:
        super().run()
        target = Path(self.build_lib) / "exolog" / "schemas"
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(HERE / "schemas", target)


setup(
    ext_modules=[Extension(
        "exolog._native._lib",
        sources=[str(p.relative_to(HERE)) for p in digest["source_files"](NATIVE)
                 if p.suffix == ".c"],
        define_macros=[("EXOLOG_NATIVE_DIGEST", '"%s"' % digest["sources_digest"](NATIVE))],
        extra_compile_args=["-O2", "-std=c11", "-ffp-contract=off", "-fvisibility=hidden"],
        optional=True,
    )],
    cmdclass={"build_py": BuildPyWithSchemas},
)
