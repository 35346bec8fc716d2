"""The robust mode's layers the results measure (the predict and realism sections): one name each."""

from __future__ import annotations

# The modes of the predict section, each a scenario key `robust` on the robust mode: the guard nominal,
# the predictive guard above it, and the guard turned towards the herd's side of the zone.
PREDICT_MODES: dict[str, tuple[tuple[str, object], ...]] = {
    "robust": (("predict", False),),
    "predictive": (("predict", True),),
    "turned": (("herd_turn", 45.0),),
}


def predict_ranges(n: int, m: int, v_D: float, v_S: float, mode: str):
    """herd sweep's ranges of a predict configuration (n dogs v m sheep, top speeds) in ``mode``."""
    from herding_core.starts import Ranges

    return Ranges(n_dogs=n, n_sheep=m, max_speed=v_D, sheep_max_speed=v_S, mode="robust", robust=PREDICT_MODES[mode])
