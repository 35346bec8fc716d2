#!/usr/bin/env python3
"""A small `ros2 run` for the project's virtual environment, where ros2cli has no wheels.

Installed as .venv/bin/ros2 by scripts/setup only when the real ros2cli is absent. It does
what `ros2 run PKG EXE [ARGS...]` does: find ``lib/PKG/EXE`` under a prefix of
AMENT_PREFIX_PATH and exec it with the arguments (``--ros-args ...`` included). A full
ROS 2 install's ros2 does the same on the same workspace.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

USAGE = (
    "usage: ros2 run [--prefix PREFIX] PACKAGE EXECUTABLE [ARGS ...]\n"
    "(this venv's ros2 knows only `run`; install ROS 2 Jazzy for the rest)"
)


def find_executable(package: str, executable: str) -> Path:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    known = False
    for prefix in prefixes:
        if (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package).exists():
            known = True
            candidate = Path(prefix) / "lib" / package / executable
            if candidate.is_file() and os.access(candidate, os.X_OK):
                return candidate
    if not known:
        sys.exit(f"Package '{package}' not found (AMENT_PREFIX_PATH: {':'.join(prefixes) or 'unset'})")
    sys.exit(f"No executable found: '{executable}' in package '{package}'")


def main(argv: list[str]) -> None:
    if len(argv) < 1 or argv[0] != "run":
        sys.exit(USAGE)
    args = argv[1:]
    prefix: list[str] = []
    if args[:1] == ["--prefix"] and len(args) >= 2:
        prefix = args[1].split()
        args = args[2:]
    if len(args) < 2:
        sys.exit(USAGE)
    exe = find_executable(args[0], args[1])
    cmd = [*prefix, str(exe), *args[2:]]
    os.execvp(cmd[0], cmd)


if __name__ == "__main__":
    main(sys.argv[1:])
