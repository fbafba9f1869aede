"""Roads under the four wheels of the full car (FL, FR, RL, RR): heights z_0 in m (up) and
rates dz_0/dt in m/s per wheel, from the one-track roads of :mod:`rt_plant.road`.

:class:`WheelRoads` holds one :class:`rt_plant.road.Road` per wheel and a delay per wheel (s):
wheel i sees road_i at t - delay_i (flat before, as every road is for t < 0). The rear wheels
follow the front ones on the same track with the wheelbase delay L / V at the vehicle speed V
when the road is driven over (it has a speed); a shaker-rig input (a sine, a twist) reaches
front and rear at once unless a speed is given.

Left and right tracks of an ISO 8608 road (``tracks=``):

* ``identical``: the same profile under both tracks (pure heave and pitch);
* ``independent``: the right track from its own seed (seed + 1000003): no coherence;
* ``coherent`` (default): per harmonic k of spatial frequency n_k, the right track's complex
  coefficient is rho_k c_L,k + sqrt(1 - rho_k^2) c_I,k, with c_L the left track's and c_I an
  independent track's coefficient of the same ISO amplitude, and rho_k = exp(-lambda_c n_k):
  waves much longer than the coherence wavelength lambda_c (``coherence=``, default 3 m, about
  twice a track width) are common to both tracks, shorter ones independent; the coherence of the
  two tracks is rho(n) and each keeps the class's PSD in expectation.

Wheel-road spec (:func:`make_wheel_roads`): any one-track spec of :func:`rt_plant.road.make_road`
plus the wheel keys ``tracks`` (identical | independent | coherent: iso only), ``coherence``
(lambda_c in m), ``side`` (both | left | right: a one-sided road, the other track flat),
``rear`` (delay | same) and ``speed`` (m/s, for the rear delay of a road that has no speed of its
own); and two kinds of the full car:

    twist    height=0.03 (m)  time=1 (s)  rise=0.5 (s)   a diagonal twist: FL and RR rise by
             height/2, FR and RL fall by height/2 (a raised-cosine ramp), all at once
    csv4     path=<file>  speed=<none> (m/s, for x_m files)   columns time_s or x_m and
             z_fl, z_fr, z_rl, z_rr (m); a missing or non-numeric column is a ConfigError

Examples: ``iso:class=C,speed=20,seed=1,tracks=coherent,coherence=3``,
``bump:height=0.05,length=2,speed=10,side=left``, ``sine:freq=1.3,speed=15,rear=delay``,
``twist:height=0.03``, ``csv4:path=road4.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from bench.contract.errors import ConfigError
from rt_plant.road_base import FloatArray, Road, RoadBase
from rt_plant.road_csv import CsvRoad
from rt_plant.road_iso8608 import Iso8608Road
from rt_plant.road_shapes import StepRoad
from rt_plant.road_spec import RANGES, make_road

__all__ = [
    "CSV4_COLUMNS",
    "TRACK_MODES",
    "WHEEL_KEYS",
    "FlatRoad",
    "Iso8608Track",
    "WheelRoads",
    "make_wheel_roads",
]

TRACK_MODES = ("identical", "independent", "coherent")
WHEEL_KEYS = ("tracks", "coherence", "side", "rear", "speed")
CSV4_COLUMNS = ("z_fl", "z_fr", "z_rl", "z_rr")
PARTNER_SEED_OFFSET = 1_000_003
"""The independent track of seed s has seed s + this."""


@dataclass(frozen=True, slots=True)
class FlatRoad(RoadBase):
    """No excitation: z_0 = 0, dz_0/dt = 0 (the other track of a one-sided road)."""

    OWNER = "flat road"

    def sample(self, t_s: float) -> tuple[float, float]:
        """(0, 0) at every time."""
        return 0.0, 0.0

    def samples(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Vectorized :meth:`sample`."""
        t = self._times(t_s)
        return np.zeros_like(t), np.zeros_like(t)


@dataclass(frozen=True, slots=True)
class Iso8608Track(Iso8608Road):
    """The right track of a coherent ISO 8608 pair (module docstring): the left track is
    ``Iso8608Road`` of the same class, speed, seed and length; ``coherence_m`` is lambda_c (m).
    """

    OWNER = "ISO 8608 right track"

    coherence_m: float = 3.0

    def harmonics(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """n_k (cycle/m), |c_k| (m) and arg c_k (rad) of the mixed coefficients."""
        n, amp, phase = Iso8608Road.harmonics(self)
        partner = Iso8608Road(
            self.road_class, self.speed_mps, self.seed + PARTNER_SEED_OFFSET, self.length_m
        )
        _, _, other = partner.harmonics()
        rho = np.exp(-self.coherence_m * n)
        c = amp * (rho * np.exp(1j * phase) + np.sqrt(1.0 - rho * rho) * np.exp(1j * other))
        return n, np.abs(c), np.angle(c)


@dataclass(frozen=True)
class WheelRoads:
    """One road per wheel (FL, FR, RL, RR) and the delay (s) with which each wheel meets it."""

    roads: tuple[Road, Road, Road, Road]
    delays_s: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    _pairs: list[tuple[Road, float]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.roads) != 4 or len(self.delays_s) != 4:
            raise ConfigError("wheel roads need four roads and four delays (FL, FR, RL, RR)")
        for d in self.delays_s:
            if not (d >= 0.0 and math.isfinite(d)):
                raise ConfigError(f"wheel road delay must be finite and >= 0 s, got {d!r}")
        object.__setattr__(self, "_pairs", list(zip(self.roads, self.delays_s, strict=True)))

    @classmethod
    def tracks(cls, left: Road, right: Road, rear_delay_s: float = 0.0) -> WheelRoads:
        """Left and right tracks; the rear wheels follow the front by ``rear_delay_s`` (s)."""
        return cls((left, right, left, right), (0.0, 0.0, rear_delay_s, rear_delay_s))

    def sample(self, t_s: float) -> tuple[list[float], list[float]]:
        """Heights (m) and rates (m/s) of the four wheels at t_s (s)."""
        z: list[float] = []
        v: list[float] = []
        for road, delay in self._pairs:
            zi, vi = road.sample(t_s - delay)
            z.append(zi)
            v.append(vi)
        return z, v

    def samples(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Vectorized :meth:`sample`: heights and rates, each (4, len(t_s))."""
        t = np.asarray(t_s, dtype=np.float64)
        pairs = [road.samples(t - delay) for road, delay in self._pairs]
        return np.stack([z for z, _ in pairs]), np.stack([v for _, v in pairs])

    def with_param(self, name: str, value: float, at_s: float | None = None) -> WheelRoads:
        """A copy with run-time parameter ``name`` set on every wheel's road that is not flat
        (a road shared by wheels, as the rear following the front, stays shared, so the rear
        meets the change a wheelbase later); ConfigError, nothing changed, where a road of
        them does not take it or no wheel has a road."""
        changed: dict[int, Road] = {}
        for road in self.roads:
            if not isinstance(road, FlatRoad) and id(road) not in changed:
                changed[id(road)] = road.with_param(name, value, at_s)
        if not changed:
            raise ConfigError(f"flat road: run-time parameter {name!r} is not supported")
        roads = tuple(changed.get(id(r), r) for r in self.roads)
        return WheelRoads(roads, self.delays_s)  # type: ignore[arg-type]

    def param(self, name: str) -> float:
        """The value of run-time parameter ``name`` on the first wheel road that is not flat;
        ConfigError where it does not apply."""
        for road in self.roads:
            if not isinstance(road, FlatRoad):
                return road.param(name)
        raise ConfigError(f"flat road: run-time parameter {name!r} is not supported")

    @property
    def end_s(self) -> float | None:
        """When every wheel's excitation is over (None: never)."""
        ends = [road.end_s for road in self.roads]
        if any(e is None for e in ends):
            return None
        return max(e + d for e, d in zip(ends, self.delays_s, strict=True))  # type: ignore[operator]


def _twist(spec: str, raw: dict[str, str]) -> WheelRoads:
    values = {"height": 0.03, "time": 1.0, "rise": 0.5}
    for key, text in raw.items():
        if key not in values:
            raise ConfigError(f"road spec {spec!r}: unknown key {key!r} for twist")
        values[key] = _number(spec, key, text, RANGES["step"][key])
    up = StepRoad(values["height"] / 2, values["time"], values["rise"])
    down = StepRoad(-values["height"] / 2, values["time"], values["rise"])
    return WheelRoads((up, down, down, up))


def _csv4(spec: str, raw: dict[str, str]) -> WheelRoads:
    unknown = set(raw) - {"path", "speed"}
    if unknown:
        raise ConfigError(f"road spec {spec!r}: unknown key {sorted(unknown)[0]!r} for csv4")
    if "path" not in raw:
        raise ConfigError(f"road spec {spec!r}: csv4 needs path=<file>")
    speed = _number(spec, "speed", raw["speed"], _SPEED) if "speed" in raw else None
    roads = tuple(CsvRoad(raw["path"], speed, column) for column in CSV4_COLUMNS)
    return WheelRoads(roads)  # type: ignore[arg-type]


_SPEED = RANGES["bump"]["speed"]
_COHERENCE = (0.0, 100.0, False, "m")
"""lambda_c: from 0 (no coherence at any wavelength) to far beyond any track width."""


def _number(spec: str, key: str, text: str, bounds: tuple[float, float, bool, str]) -> float:
    """A number of a wheel-road spec within bounds (minimum, maximum, minimum excluded, unit),
    the ranges of rt_plant.road_spec.RANGES."""
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"road spec {spec!r}: {key}={text!r} is not a number") from None
    lo, hi, lo_open, unit = bounds
    if not (math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi):
        where = f"{'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}"
        raise ConfigError(f"road spec {spec!r}: {key}={text} is out of range {where}")
    return value


def _split(spec: str) -> tuple[str, dict[str, str], list[str]]:
    """kind, the wheel keys' values and the remaining key=value parts of a spec."""
    kind, _, rest = spec.strip().partition(":")
    wheel: dict[str, str] = {}
    kept: list[str] = []
    for part in rest.split(",") if rest.strip() else []:
        key, eq, value = part.partition("=")
        name = key.strip().lower()
        if eq and name in WHEEL_KEYS and not (name == "speed" and _has_speed(kind)):
            if name in wheel:
                raise ConfigError(f"road spec {spec!r}: key {name!r} given twice")
            wheel[name] = value.strip()
        else:
            kept.append(part)
    return kind.strip().lower(), wheel, kept


def _has_speed(kind: str) -> bool:
    return kind.strip().lower() in ("iso", "bump", "csv", "csv4")


def make_wheel_roads(spec: str, wheelbase_m: float) -> WheelRoads:
    """The four wheels' roads from a wheel-road spec (module docstring); the rear delay is
    wheelbase_m / speed."""
    kind, wheel, kept = _split(spec)
    if kind in ("twist", "csv4"):
        if wheel:
            raise ConfigError(f"road spec {spec!r}: {kind} takes no {next(iter(wheel))!r}")
        raw = dict(p.partition("=")[::2] for p in kept)
        raw = {k.strip().lower(): v.strip() for k, v in raw.items()}
        return _twist(spec, raw) if kind == "twist" else _csv4(spec, raw)
    one_track = ":".join((kind, ",".join(kept))) if kept else kind
    road = make_road(one_track)
    tracks = wheel.get("tracks", "coherent" if kind == "iso" else "identical").lower()
    if tracks not in TRACK_MODES:
        raise ConfigError(
            f"road spec {spec!r}: tracks must be one of {', '.join(TRACK_MODES)}, got {tracks!r}"
        )
    if tracks != "identical" and not isinstance(road, Iso8608Road):
        raise ConfigError(f"road spec {spec!r}: tracks={tracks} needs an iso road")
    right = road
    if isinstance(road, Iso8608Road) and tracks != "identical":
        coherence = _number(spec, "coherence", wheel.get("coherence", "3"), _COHERENCE)
        args = (road.road_class, road.speed_mps, road.seed, road.length_m, road.fade_in_s)
        if tracks == "independent":
            seed = road.seed + PARTNER_SEED_OFFSET
            right = Iso8608Road(args[0], args[1], seed, *args[3:], road.grid_step_m)
        else:
            right = Iso8608Track(*args, road.grid_step_m, coherence)
    elif "coherence" in wheel:
        raise ConfigError(f"road spec {spec!r}: coherence applies to tracks=coherent only")
    side = wheel.get("side", "both").lower()
    if side not in ("both", "left", "right"):
        raise ConfigError(f"road spec {spec!r}: side must be both, left or right, got {side!r}")
    left = FlatRoad() if side == "right" else road
    if side == "left":
        right = FlatRoad()
    speed = _speed(spec, road, wheel)
    rear = wheel.get("rear", "delay" if speed is not None else "same").lower()
    if rear not in ("delay", "same"):
        raise ConfigError(f"road spec {spec!r}: rear must be delay or same, got {rear!r}")
    if rear == "delay" and speed is None:
        raise ConfigError(f"road spec {spec!r}: rear=delay needs speed=<m/s>")
    delay = wheelbase_m / speed if rear == "delay" and speed is not None else 0.0
    return WheelRoads.tracks(left, right, delay)


def _speed(spec: str, road: Road, wheel: dict[str, str]) -> float | None:
    own = getattr(road, "speed_mps", None)
    if "speed" in wheel:
        return _number(spec, "speed", wheel["speed"], _SPEED)
    return float(own) if own is not None else None


def wheel_roads_of(roads: Sequence[Road] | WheelRoads) -> WheelRoads:
    """A WheelRoads from four roads (no delays) or itself."""
    if isinstance(roads, WheelRoads):
        return roads
    return WheelRoads(tuple(roads))  # type: ignore[arg-type]
