"""The prose of docs/RESULTS.md, out of the renderer's code: ``prose/results.md`` holds every
paragraph as a block under a ``<!-- key -->`` line, its numbers as ``str.format`` fields
(``{d[runs]}``, ``{r[breach_rate]:.1%}``) that the renderer fills from the data it measured.
A block is one line of the document per line of the block; edit the words there, not here.
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path
from typing import Any

PROSE = Path(__file__).resolve().parent / "prose"
_MARK = re.compile(r"^<!-- (\S+) -->\n", re.M)


@cache
def blocks(doc: str = "results") -> dict[str, str]:
    """Every block of prose/DOC.md by key (what comes before the first key is the file's preface)."""
    parts = _MARK.split((PROSE / f"{doc}.md").read_text())
    out = {}
    for key, body in zip(parts[1::2], parts[2::2], strict=True):
        if key in out:
            raise ValueError(f"prose/{doc}.md: block {key!r} twice")
        out[key] = body.removesuffix("\n\n")
    return out


def prose(key: str, **values: Any) -> str:
    """The block ``key`` of prose/results.md with its fields filled from ``values``."""
    try:
        text = blocks()[key]
    except KeyError:
        raise KeyError(f"prose/results.md has no block {key!r}") from None
    return text.format(**values)
