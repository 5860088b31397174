"""Run directories: ``runs/<timestamp>/`` with the config used and a ``runs/latest`` link."""

from __future__ import annotations

import datetime as _dt
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pivot_nav.config import PivotConfig, save_config

__all__ = ["RunDir"]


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
