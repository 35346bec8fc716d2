"""The scenario library that ships with herding_core, found by name or by path."""

from __future__ import annotations

from pathlib import Path

import yaml

LIBRARY = Path(__file__).resolve().parent / "scenarios"  # package data: the same with pip and colcon


def scenario_dir() -> Path:
    """The folder of the library's scenario files."""
    return LIBRARY


def resolve(name_or_path: str) -> Path:
    """A path to an existing file, or the name of a library scenario (with or without .yaml)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    for cand in (LIBRARY / name_or_path, LIBRARY / f"{name_or_path}.yaml"):
        if cand.is_file():
            return cand
    known = ", ".join(sorted(x.stem for x in LIBRARY.glob("*.yaml")))
    raise FileNotFoundError(f"no scenario file or library scenario named {name_or_path!r} (library: {known})")


def listing() -> list[tuple[str, str]]:
    """(name, description) of every library scenario."""
    out = []
    for f in sorted(LIBRARY.glob("*.yaml")):
        try:
            desc = (yaml.safe_load(f.read_text()) or {}).get("description", "")
        except yaml.YAMLError:
            desc = "(unreadable YAML)"
        out.append((f.stem, desc))
    return out
