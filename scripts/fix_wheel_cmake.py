#!/usr/bin/env python3
"""Make the ROS 2 wheels' exported CMake targets point at this machine's Python.

The wheels are built in a manylinux container, and their ``share/**/*.cmake`` files name
that builder's ``/opt/python/cp311-cp311`` include folders (Python's and numpy's). CMake
refuses a target whose include folder does not exist, so an interface package such as
herding_msgs cannot be built against the wheels until those paths are rewritten.

Usage: fix_wheel_cmake.py VENV
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

_BUILDER = re.compile(
    r"/opt/python/cp3\d+-cp3\d+(?:/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include|/include/python3\.\d+)"
)


def local_path(match: re.Match[str]) -> str:
    text = match.group(0)
    if "numpy" in text:
        return numpy.get_include()
    return sysconfig.get_paths()["include"]


def main(venv: Path) -> int:
    changed = 0
    for path in (venv / "share").rglob("*.cmake"):
        text = path.read_text()
        if "/opt/python/" not in text:
            continue
        new = _BUILDER.sub(local_path, text)
        if "/opt/python/" in new:
            print(f"fix_wheel_cmake: unknown builder path left in {path}", file=sys.stderr)
            return 1
        path.write_text(new)
        changed += 1
    print(f"fix_wheel_cmake: rewrote {changed} CMake files", file=sys.stderr)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sys.exit(main(Path(sys.argv[1])))
