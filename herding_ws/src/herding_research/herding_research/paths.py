"""Where the research tools read and write: the repository checkout they run from."""

from __future__ import annotations

import os
from pathlib import Path

# scripts/_env.sh sets HERDING_ROOT; else this file's place in the checkout
# (herding_ws/src/herding_research/herding_research/paths.py).
ROOT = Path(os.environ.get("HERDING_ROOT") or Path(__file__).resolve().parents[4])
DOCS = ROOT / "docs"
FIGURES = DOCS / "figures"
BENCH_RESULTS = ROOT / "bench" / "results.json"
