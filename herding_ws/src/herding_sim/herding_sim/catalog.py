"""The scenario library installed with herding_sim, found by name or by path."""

from __future__ import annotations

from pathlib import Path

import yaml


def scenario_dir() -> Path:
    """share/herding_sim/scenarios of the installed package, else the source tree's."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            d = Path(get_package_share_directory("herding_sim")) / "scenarios"
            if d.is_dir():
                return d
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return Path(__file__).resolve().parent.parent / "scenarios"


def resolve(name_or_path: str) -> Path:
    """A path to an existing file, or the name of a library scenario (with or without .yaml)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    lib = scenario_dir()
    for cand in (lib / name_or_path, lib / f"{name_or_path}.yaml"):
        if cand.is_file():
            return cand
    known = ", ".join(sorted(x.stem for x in lib.glob("*.yaml")))
    raise FileNotFoundError(f"no scenario file or library scenario named {name_or_path!r} (library: {known})")


def listing() -> list[tuple[str, str]]:
    """(name, description) of every library scenario."""
    out = []
    for f in sorted(scenario_dir().glob("*.yaml")):
        try:
            desc = (yaml.safe_load(f.read_text()) or {}).get("description", "")
        except yaml.YAMLError:
            desc = "(unreadable YAML)"
        out.append((f.stem, desc))
    return out
