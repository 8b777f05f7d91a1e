"""Write an :class:`FMUModel` as an FMU: C sources, a compiled binary for this platform, the descriptions.

The archive follows the standard's layout (FMI 2.0 §2.3, FMI 3.0 §2.5): ``modelDescription.xml``,
``binaries/<platform>/<identifier>.so`` (FMI 2.0: ``linux64``; FMI 3.0: ``x86_64-linux``), ``sources/`` with
every file the binary is built from (listed in ``SourceFiles`` for FMI 2.0 and ``buildDescription.xml`` for
FMI 3.0), so that an importer on another platform rebuilds it (``fmpy compile``).  The build runs in a
temporary directory; the FMU is moved into place atomically.
"""

from __future__ import annotations

import os
import pathlib
import platform
import shutil
import subprocess
import sys
import zipfile

from ...errors import ExportError
from ..atomic import atomic_target, build_directory
from ._description import build_description, header_files, lx_model_header, model_description, source_files

_C_DIR = pathlib.Path(__file__).with_name("c")

#: The compiler flags of the binary linexport builds: ISO C99, position-independent, optimised without
#: value-changing transformations (no -ffast-math; -ffp-contract=off, so that a compiler that could fuse
#: multiply-adds gives the same bits as one that cannot).
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-Wall")


def compiler() -> str:
    """The C compiler on the PATH (``$CC``, gcc or cc), or ExportError."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc or not shutil.which(cc.split()[0]):
        raise ExportError("FMU export needs a C compiler (gcc or cc, or $CC) on the PATH; none was found")
    return cc


def fmi_headers() -> pathlib.Path:
    """The FMI 2.0 and 3.0 headers, from the FMPy installation (the standard's own files)."""
    import fmpy

    root = pathlib.Path(fmpy.__file__).parent / "c-code"
    if not (root / "fmi3Functions.h").is_file() or not (root / "fmi2Functions.h").is_file():
        raise ExportError("the FMI headers (fmi2Functions.h, fmi3Functions.h) were not found in the FMPy installation")
    return root


def platform_folder(fmi_version: int) -> str:
    """The binaries/ folder of this platform, as FMI ``fmi_version`` names it."""
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}.get(machine, machine)
    system = {"linux": "linux", "darwin": "darwin", "win32": "windows"}.get(sys.platform, sys.platform)
    if fmi_version == 3:
        return f"{arch}-{system}"
    bits = "64" if arch in ("x86_64", "aarch64") else "32"
    return {"linux": "linux", "darwin": "darwin", "windows": "win"}[system] + bits


def _suffix() -> str:
    return {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")


def write_sources(model, fmi_version: int, directory: pathlib.Path) -> None:
    """The C sources of ``model`` (its generated equations and linexport's FMI layer) into ``directory``."""
    import casadi as ca

    ident = model.identifier
    cg = ca.CodeGenerator(f"{ident}_model.c", {"with_header": True})
    for f in model.functions.values():
        cg.add(f)
    cg.generate(str(directory) + os.sep)
    (directory / "lx_model.h").write_text(lx_model_header(model))
    shutil.copyfile(_C_DIR / "lx_core.h", directory / "lx_core.h")
    shutil.copyfile(_C_DIR / f"lx_fmi{fmi_version}.c", directory / f"lx_fmi{fmi_version}.c")
    if fmi_version == 3:
        (directory / "buildDescription.xml").write_text(build_description(model))


def compile_binary(model, fmi_version: int, sources: pathlib.Path, target: pathlib.Path) -> None:
    """Compile ``sources`` into the shared library ``target``."""
    cc = compiler()
    cmd = [*cc.split(), *CFLAGS, "-shared", "-I", str(sources), "-I", str(fmi_headers()),
           *[str(sources / f) for f in source_files(model, fmi_version)], "-o", str(target), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ExportError(f"FMU export: compiling the FMU's C sources failed ({cc}):\n{proc.stderr.strip()[-2000:]}")


def write_fmu(model, path: pathlib.Path, fmi_version: int, kind: str) -> pathlib.Path:
    """Build and pack the FMU of ``model`` at ``path`` (atomically)."""
    ident = model.identifier
    try:
        with build_directory("fmu") as build:
            build = pathlib.Path(build)
            sources = build / "sources"
            sources.mkdir()
            write_sources(model, fmi_version, sources)
            binary = build / "binaries" / platform_folder(fmi_version) / f"{ident}{_suffix()}"
            binary.parent.mkdir(parents=True)
            compile_binary(model, fmi_version, sources, binary)
            (build / "modelDescription.xml").write_text(model_description(model, fmi_version, kind))
            members = ["modelDescription.xml", binary.relative_to(build).as_posix(),
                       *[f"sources/{f}" for f in [*source_files(model, fmi_version), *header_files(model)]]]
            if fmi_version == 3:
                members.append("sources/buildDescription.xml")
            with atomic_target(path) as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
                for member in members:
                    zf.write(build / member, member)
    except OSError as exc:
        raise ExportError(f"FMU export: cannot write {path}: {exc.strerror or exc}") from None
    except RuntimeError as exc:  # CasADi's code generator
        raise ExportError(f"FMU export: CasADi failed ({str(exc).strip().splitlines()[-1]})") from None
    return path
