"""Faults that `herd run` injects into the graph, from its command-line options.

    --kill dog_1@10          SIGKILL that dog's controller process at t = 10 s (or any process
                             of the run by its name: dog_1_bridge, ...)
    --restart dog_1@10:12    kill that process at t = 10 s and start it again at t = 12 s, as a
                             respawn would (a dog's controller, or a bridge: dog_1_bridge)
    --drop /herding/dual:0.2 every dog ignores each multiplier message with probability 0.2
    --delay MOCAP:0.03       every mocap frame reaches the graph 0.03 s late
    --freeze sheep_2@5:1.5   that body's pose is not published from t = 5 s for 1.5 s
    --nan dog_0@8            that body's pose at the frame of t = 8 s is NaN
    --glitch sheep_1@5:0.4   that body's pose at the frame of t = 5 s is 0.4 m off (+x): a glitch
    --swap dog_0,sheep_2@8   those two bodies' poses exchanged for 0.5 s from t = 8 s (labels swapped)

Times are simulated seconds. Each option may be given several times (``--delay`` once). Every
spec is checked against the scenario before any process starts; a bad one is refused with a
message naming the option and what is wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from herding_core.registry import CONTROLLERS, distributed
from herding_core.scenario import Scenario
from herding_ros.topics import DUAL_TOPIC

DROPPABLE = (DUAL_TOPIC,)
SWAP_SECONDS = 0.5  # how long --swap exchanges two bodies' poses


class FaultError(ValueError):
    """A fault option that cannot be injected; the message names the option."""


@dataclass(frozen=True)
class Faults:
    kill: tuple[tuple[str, float], ...] = ()  # (process name, t)
    drop: tuple[tuple[str, float], ...] = ()  # (topic, probability)
    delay: float = 0.0  # mocap latency, s
    freeze: tuple[tuple[str, float, float], ...] = ()  # (body, t, duration)
    nan: tuple[tuple[str, float], ...] = ()  # (body, t)
    glitch: tuple[tuple[str, float, float], ...] = ()  # (body, t, displacement in m)
    swap: tuple[tuple[str, str, float], ...] = ()  # (body, body, t): exchanged for SWAP_SECONDS
    restart: tuple[tuple[str, float], ...] = ()  # (process name, t): started again (its kill is in ``kill``)

    def __bool__(self) -> bool:
        return bool(self.kill or self.drop or self.delay or self.freeze or self.nan or self.glitch or self.swap)

    def node_params(self, scenario: Scenario) -> dict[str, dict[str, object]]:
        """Parameters per launcher process name that inject the faults the nodes carry out."""
        out: dict[str, dict[str, object]] = {}
        sim: dict[str, object] = {}
        if self.delay:
            sim["latency"] = self.delay
        if self.freeze:
            sim["fault_freeze"] = ",".join(f"{b}@{t:g}:{d:g}" for b, t, d in self.freeze)
        if self.nan:
            sim["fault_nan"] = ",".join(f"{b}@{t:g}" for b, t in self.nan)
        if self.glitch:
            sim["fault_glitch"] = ",".join(f"{b}@{t:g}:{d:g}" for b, t, d in self.glitch)
        if self.swap:
            sim["fault_swap"] = ",".join(f"{a}+{b}@{t:g}:{SWAP_SECONDS:g}" for a, b, t in self.swap)
        if self.kill:  # the simulator holds each kill's frame until the launcher has done it
            sim["fault_kill"] = ",".join(f"{n}@{t:g}" for n, t in self.kill)
        if self.restart:  # and each restart's, until the process is back in the graph
            sim["fault_restart"] = ",".join(f"{n}@{t:g}" for n, t in self.restart)
        if sim:
            out["sheep_sim"] = sim
        for topic, p in self.drop:
            if topic == DUAL_TOPIC:
                for d in scenario.dogs:
                    out.setdefault(f"{d.name}_controller", {})["fault_drop_dual"] = p
        return out

    def describe(self) -> list[str]:
        out = [f"kill {n} at t = {t:g} s" for n, t in self.kill]
        out += [f"start {n} again at t = {t:g} s" for n, t in self.restart]
        out += [f"drop {p:.0%} of {topic}" for topic, p in self.drop]
        out += [f"delay the mocap by {self.delay:g} s"] if self.delay else []
        out += [f"freeze {b} at t = {t:g} s for {d:g} s" for b, t, d in self.freeze]
        out += [f"NaN pose of {b} at t = {t:g} s" for b, t in self.nan]
        out += [f"a pose of {b} {d:g} m off at t = {t:g} s" for b, t, d in self.glitch]
        out += [f"{a} and {b} swapped for {SWAP_SECONDS:g} s from t = {t:g} s" for a, b, t in self.swap]
        return out


def _time(opt: str, spec: str, text: str, s: Scenario) -> float:
    t = _number(opt, spec, text, "a time in seconds")
    if not math.isfinite(t) or t < 0 or t > s.duration:
        raise FaultError(f"{opt} {spec!r}: t = {text} s is outside the run (0 .. {s.duration:g} s)")
    return t


def _number(opt: str, spec: str, text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise FaultError(f"{opt} {spec!r}: {text!r} is not {what}") from None


def _body(opt: str, spec: str, body: str, bodies: list[str]) -> str:
    if body not in bodies:
        raise FaultError(f"{opt} {spec!r}: no body {body!r} in the scenario ({', '.join(bodies)})")
    return body


def _split(opt: str, spec: str, sep: str, form: str, part: str | None = None) -> tuple[str, str]:
    text = spec if part is None else part
    if sep not in text:
        raise FaultError(f"{opt} {spec!r}: expected {form}")
    a, b = text.rsplit(sep, 1)
    return a, b


def parse_faults(
    s: Scenario,
    kill: list[str] | None = None,
    drop: list[str] | None = None,
    delay: list[str] | None = None,
    freeze: list[str] | None = None,
    nan: list[str] | None = None,
    glitch: list[str] | None = None,
    swap: list[str] | None = None,
    restart: list[str] | None = None,
) -> Faults:
    bodies = [b.name for b in s.sheep + s.dogs]
    dogs = [d.name for d in s.dogs]
    processes = ["monitor", "sheep_sim"] + [f"{d}_{k}" for d in dogs for k in ("controller", "bridge")]

    def process(opt: str, spec: str, name: str) -> str:
        proc = f"{name}_controller" if name in dogs else name
        if proc not in processes:
            known = ", ".join(dogs + processes)
            raise FaultError(f"{opt} {spec!r}: no process {name!r} (known: {known})")
        if proc in ("monitor", "sheep_sim"):
            raise FaultError(f"{opt} {spec!r}: killing {proc} ends the run, not a fault it can survive")
        return proc

    kills, restarts = [], []
    for spec in kill or []:
        name, t = _split("--kill", spec, "@", "NAME@T, e.g. dog_1@10")
        kills.append((process("--kill", spec, name), _time("--kill", spec, t, s)))
    for spec in restart or []:
        form = "NAME@T_KILL:T_START, e.g. dog_1@10:12"
        name, rest = _split("--restart", spec, "@", form)
        t_kill, t_back = _split("--restart", spec, ":", form, rest)
        proc = process("--restart", spec, name)
        t0, t1 = _time("--restart", spec, t_kill, s), _time("--restart", spec, t_back, s)
        if t1 <= t0:
            raise FaultError(
                f"--restart {spec!r}: the start (t = {t_back} s) must come after the kill (t = {t_kill} s)"
            )
        kills.append((proc, t0))
        restarts.append((proc, t1))
    killed = [k[0] for k in kills]
    twice = sorted({n for n in killed if killed.count(n) > 1})
    if twice:
        raise FaultError(f"--kill/--restart: {', '.join(twice)} killed more than once (one kill per process)")
    drops = []
    for spec in drop or []:
        topic, p = _split("--drop", spec, ":", "TOPIC:P, e.g. /herding/dual:0.2")
        if topic not in DROPPABLE:
            raise FaultError(f"--drop {spec!r}: only {', '.join(DROPPABLE)} can be dropped")
        prob = _number("--drop", spec, p, "a probability")
        if not 0.0 <= prob <= 1.0:
            raise FaultError(f"--drop {spec!r}: the probability must be in [0, 1], got {p}")
        if not distributed(s.controller):
            others = ", ".join(c for c in CONTROLLERS if distributed(c))
            raise FaultError(f"--drop {spec!r}: {s.controller} exchanges no multipliers ({others} does)")
        drops.append((topic, prob))
    lat = 0.0
    if delay:
        if len(delay) > 1:
            raise FaultError("--delay: give it once")
        topic, d = _split("--delay", delay[0], ":", "MOCAP:SECONDS, e.g. MOCAP:0.03")
        if topic != "MOCAP":
            raise FaultError(f"--delay {delay[0]!r}: only MOCAP (every pose) can be delayed")
        lat = _number("--delay", delay[0], d, "a time in seconds")
        if not (math.isfinite(lat) and 0.0 <= lat <= 5.0):
            raise FaultError(f"--delay {delay[0]!r}: the delay must be in [0, 5] s, got {d}")
    freezes = []
    for spec in freeze or []:
        body, rest = _split("--freeze", spec, "@", "BODY@T:DURATION, e.g. sheep_2@5:1.5")
        t, d = _split("--freeze", spec, ":", "BODY@T:DURATION, e.g. sheep_2@5:1.5", rest)
        _body("--freeze", spec, body, bodies)
        dur = _number("--freeze", spec, d, "a duration in seconds")
        if not (math.isfinite(dur) and dur > 0):
            raise FaultError(f"--freeze {spec!r}: the duration must be > 0 s, got {d}")
        freezes.append((body, _time("--freeze", spec, t, s), dur))
    nans = []
    for spec in nan or []:
        body, t = _split("--nan", spec, "@", "BODY@T, e.g. dog_0@8")
        nans.append((_body("--nan", spec, body, bodies), _time("--nan", spec, t, s)))
    glitches = []
    for spec in glitch or []:
        body, rest = _split("--glitch", spec, "@", "BODY@T:METRES, e.g. sheep_1@5:0.4")
        t, d = _split("--glitch", spec, ":", "BODY@T:METRES, e.g. sheep_1@5:0.4", rest)
        off = _number("--glitch", spec, d, "a distance in metres")
        if not (math.isfinite(off) and 0 < off <= 100):
            raise FaultError(f"--glitch {spec!r}: the jump must be in (0, 100] m, got {d}")
        glitches.append((_body("--glitch", spec, body, bodies), _time("--glitch", spec, t, s), off))
    swaps = []
    for spec in swap or []:
        pair, t = _split("--swap", spec, "@", "BODY,BODY@T, e.g. dog_0,sheep_2@8")
        a, b = _split("--swap", spec, ",", "BODY,BODY@T, e.g. dog_0,sheep_2@8", pair)
        if a == b:
            raise FaultError(f"--swap {spec!r}: two different bodies")
        swaps.append((_body("--swap", spec, a, bodies), _body("--swap", spec, b, bodies), _time("--swap", spec, t, s)))
    return Faults(
        tuple(kills), tuple(drops), lat, tuple(freezes), tuple(nans), tuple(glitches), tuple(swaps), tuple(restarts)
    )


def parse_windows(text: str, with_duration: bool) -> list[tuple[str, float, float]]:
    """The sheep_sim parameters fault_freeze ('b@t:d,...') and fault_nan ('b@t,...')."""
    out = []
    for item in filter(None, (x.strip() for x in text.split(","))):
        body, rest = item.split("@", 1)
        if with_duration:
            t, d = rest.split(":", 1)
            out.append((body, float(t), float(d)))
        else:
            out.append((body, float(rest), 0.0))
    return out
