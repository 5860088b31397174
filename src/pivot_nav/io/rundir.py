"""Run directories: ``runs/<timestamp>/`` with the config used, the command, its provenance
(``provenance.json``: package version, source commit, Python, time) and a ``runs/latest`` link."""

from __future__ import annotations

import datetime as _dt
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pivot_nav.config import PivotConfig, save_config

__all__ = ["RunDir", "provenance", "write_provenance"]


@dataclass(frozen=True)
class RunDir:
    """A directory holding one CLI run's outputs and the config it used."""

    path: Path

    @classmethod
    def create(
        cls,
        root: str | Path = "runs",
        *,
        name: str | None = None,
        config: PivotConfig | None = None,
        command: str | None = None,
    ) -> RunDir:
        """Make ``root/<timestamp>[-name]/``, write ``config.yaml``, point ``root/latest`` at it."""
        base = Path(root)
        base.mkdir(parents=True, exist_ok=True)
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        stem = f"{stamp}-{name}" if name else stamp
        path = base / stem
        k = 1
        while path.exists():
            k += 1
            path = base / f"{stem}-{k}"
        path.mkdir(parents=True)
        run = cls(path)
        if config is not None:
            save_config(config, path / "config.yaml")
        if command is not None:
            (path / "command.txt").write_text(command + "\n", encoding="utf-8")
        write_provenance(path, command)
        latest = base / "latest"
        try:
            if latest.is_symlink() or latest.exists():
                latest.unlink()
            os.symlink(path.name, latest, target_is_directory=True)
        except OSError:
            # Filesystems without symlinks get a text pointer instead.
            (base / "latest.txt").write_text(path.name + "\n", encoding="utf-8")
        return run

    def file(self, name: str) -> Path:
        """Path of a file inside the run directory (parents created)."""
        p = self.path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def write_json(self, name: str, obj: Any) -> Path:
        """Write ``obj`` as indented JSON."""
        import json

        p = self.file(name)
        p.write_text(json.dumps(obj, indent=2, default=float) + "\n", encoding="utf-8")
        return p


def _source_commit() -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git checkout the package runs from; (None, None) when not one."""
    import subprocess

    src = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no", "--", "."],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None, None
    return (head or None), bool(status.strip())


def provenance(command: str | None = None) -> dict[str, Any]:
    """What produced a run: package version, source commit (and whether it had local changes),
    Python, numpy and numba versions, the CPU the kernels were compiled for, UTC time and the
    command line.

    Runs are deterministic on one machine, not across CPUs: numba compiles each kernel for the
    CPU it runs on (its instruction set, and with ``fastmath`` the order of some sums), and
    numpy picks its SIMD loops by CPU, so a closed-loop run on another CPU can take a decision
    the other way at a boundary and diverge from there. ``cpu`` says which one a run had."""
    import platform
    from importlib import metadata

    def _version(dist: str) -> str | None:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    commit, dirty = _source_commit()
    return {
        "pivot_nav_version": _version("pivot-nav"),
        "commit": commit,
        "dirty": dirty,
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "numba": _version("numba"),
        "cpu": _host_cpu(),
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": command,
    }


def _host_cpu() -> str | None:
    """The CPU name LLVM compiles numba's kernels for (``znver4``, ``skylake-avx512``,
    ``neoverse-n1``...; numba's ``NUMBA_CPU_NAME`` where set), or the platform's machine name
    when llvmlite is missing."""
    import os
    import platform

    if os.environ.get("NUMBA_CPU_NAME"):
        return os.environ["NUMBA_CPU_NAME"]
    try:
        import llvmlite.binding as llvm
    except ImportError:
        return platform.machine() or None
    return str(llvm.get_host_cpu_name()) or None


def write_provenance(path: str | Path, command: str | None = None) -> Path:
    """Write ``provenance.json`` (see :func:`provenance`) into the run directory ``path``."""
    import json

    out = Path(path) / "provenance.json"
    out.write_text(json.dumps(provenance(command), indent=2) + "\n", encoding="utf-8")
    return out
