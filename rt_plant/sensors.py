"""Sensor models of the four plant sensors as seen by a fixed-rate sampler (the paper's DS2003
A/D board): body accelerometer (m/s^2), wheel accelerometer (m/s^2), wheel-load force sensor
(N, static load included) and spring-travel sensor (m, z_B - z_W, > 0 rebound).

Each channel, per sample k with period T = sample_period_s::

    y_f[k] = a y_f[k-1] + (1 - a) x[k],  a = exp(-2 pi f_c T)   (bandwidth f_c; a = 0 if None)
    y[k]   = y_f[k] + bias + noise_std * N(0, 1)
    wheel load only: y[k] = max(y[k], 0)                          (a load cell cannot pull)

The low-pass is the exact discretization (pole mapping, unit DC gain) of a first-order lag
with cut-off f_c, and it acts on the *sampled* signal: call ``measure`` once per sample period.
Its gain at f_c is close to 1/sqrt(2) only while f_c << 1/(2T) (within about 1 % for
f_c < 0.05/T); near Nyquist the discrete gain differs (see ``lowpass_gain``). The filter state
starts at the first input (no start-up transient). ``noise_std`` is the rms of the output noise,
white at the sample rate (it is specified over the sensor's bandwidth already, so it is not
filtered again). Quantization is optional and comes last (the bus's DBC quantization in SIL; on
the rig the DBC codec does it).

:class:`SensorBank` is the scalar form (Python floats, one quarter car), :class:`BatchSensorBank`
its twin over B quarter cars (numpy arrays): the same filter kernel (:func:`lowpass_step`), the
same noise terms (:func:`noise_terms`) from the same streams (:class:`NoiseStream`, one per seed,
four standard normals per sample in channel order), so lane b of a batch with seed s equals a
scalar bank with seed s, bit for bit.

Profiles (SENSOR_PROFILES):

* ``"ideal"``: no noise, no bias, no bandwidth limit: the sensors pass the true values.
* ``"realistic"``: automotive-grade values.
  - Body accelerometer (MEMS, +-5 g class): noise 0.02 m/s^2 rms, bias 0.02 m/s^2 (after
    calibration; temperature drift dominates), bandwidth 200 Hz (well above the 1-2 Hz body mode
    and the 80 Hz of comfort weighting).
  - Wheel accelerometer (MEMS, +-50 g class): noise 0.2 m/s^2 rms, bias 0.2 m/s^2, bandwidth
    400 Hz (wheel hop is at 10-15 Hz; wheel-side sensors are specified wider). With the 2 ms
    sampler this is beyond Nyquist (250 Hz), so it only slightly smooths the samples.
  - Wheel-load force sensor (strain-gauge load cell with amplifier): noise 5 N rms (about 0.1 %
    of the 4032 N static load), bias 10 N, bandwidth 200 Hz (conditioning amplifier).
  - Spring-travel sensor (Hall / potentiometric linear sensor): noise 0.05 mm rms, bias
    0.1 mm, bandwidth 100 Hz (the relative velocity is derived from it, so its filter is kept
    well above wheel hop but below Nyquist to limit derivative noise).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError
from bench.contract.quantize import ArrayQuantizer
from bench.contract.signals import SensorSample

__all__ = [
    "DEFAULT_NOISE_MEMORY_BYTES",
    "DEFAULT_SAMPLE_PERIOD_S",
    "SENSOR_CHANNELS",
    "SENSOR_PROFILES",
    "BatchChannelBank",
    "BatchSensorBank",
    "NoiseStream",
    "SensorBank",
    "SensorBatch",
    "SensorChannelParams",
    "SensorParams",
    "lowpass_coefficient",
    "lowpass_gain",
    "lowpass_step",
    "noise_terms",
    "sensor_profile",
]

FloatArray = npt.NDArray[np.float64]

#: Sampling period of the sensor A/D in s (500 Hz).
DEFAULT_SAMPLE_PERIOD_S = 0.002

#: Channel names, in the order of SensorSample.
SENSOR_CHANNELS = ("body_accel", "wheel_accel", "wheel_load", "spring_travel")


@dataclass(frozen=True, slots=True)
class SensorChannelParams:
    """One channel, all in the channel's SI unit (m/s^2, N or m).

    noise_std: rms of the additive white output noise. bias: constant offset added to the output.
    bandwidth_hz: first-order low-pass cut-off in Hz, None for no bandwidth limit.
    """

    noise_std: float = 0.0
    bias: float = 0.0
    bandwidth_hz: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.noise_std) or self.noise_std < 0.0:
            raise ConfigError(f"sensor noise_std must be finite and >= 0, got {self.noise_std!r}")
        if not math.isfinite(self.bias):
            raise ConfigError(f"sensor bias must be finite, got {self.bias!r}")
        bw = self.bandwidth_hz
        if bw is not None and (not math.isfinite(bw) or bw <= 0.0):
            raise ConfigError(f"sensor bandwidth_hz must be > 0 or None, got {bw!r}")


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Parameters of the four channels: body_accel (m/s^2), wheel_accel (m/s^2),
    wheel_load (N) and spring_travel (m)."""

    body_accel: SensorChannelParams = SensorChannelParams()
    wheel_accel: SensorChannelParams = SensorChannelParams()
    wheel_load: SensorChannelParams = SensorChannelParams()
    spring_travel: SensorChannelParams = SensorChannelParams()

    def channels(self) -> tuple[SensorChannelParams, ...]:
        """The four channels in SENSOR_CHANNELS order."""
        return tuple(getattr(self, name) for name in SENSOR_CHANNELS)

    def without_noise(self) -> SensorParams:
        """A copy with noise_std = 0 on every channel (bias and bandwidth kept)."""
        return SensorParams(*(dataclasses.replace(c, noise_std=0.0) for c in self.channels()))


SENSOR_PROFILES: dict[str, SensorParams] = {
    "ideal": SensorParams(),
    "realistic": SensorParams(
        body_accel=SensorChannelParams(noise_std=0.02, bias=0.02, bandwidth_hz=200.0),
        wheel_accel=SensorChannelParams(noise_std=0.2, bias=0.2, bandwidth_hz=400.0),
        wheel_load=SensorChannelParams(noise_std=5.0, bias=10.0, bandwidth_hz=200.0),
        spring_travel=SensorChannelParams(noise_std=0.05e-3, bias=0.1e-3, bandwidth_hz=100.0),
    ),
}


def sensor_profile(name: str) -> SensorParams:
    """The named sensor profile ("ideal", "realistic"); ConfigError if unknown."""
    try:
        return SENSOR_PROFILES[name]
    except KeyError:
        raise ConfigError(
            f"unknown sensor profile {name!r} (one of {', '.join(SENSOR_PROFILES)})"
        ) from None


def lowpass_coefficient(bandwidth_hz: float | None, sample_period_s: float) -> float:
    """Pole a = exp(-2 pi f_c T) of the discrete first-order low-pass (0 for None)."""
    if bandwidth_hz is None:
        return 0.0
    return math.exp(-2.0 * math.pi * bandwidth_hz * sample_period_s)


def lowpass_gain(bandwidth_hz: float | None, sample_period_s: float, frequency_hz: float) -> float:
    """Magnitude of the discrete low-pass (1 - a) / (1 - a e^{-j w T}) at frequency_hz."""
    a = lowpass_coefficient(bandwidth_hz, sample_period_s)
    wt = 2.0 * math.pi * frequency_hz * sample_period_s
    return (1.0 - a) / abs(1.0 - a * complex(math.cos(wt), -math.sin(wt)))


def _check_period(sample_period_s: float) -> None:
    if not math.isfinite(sample_period_s) or sample_period_s <= 0.0:
        raise ConfigError(f"sensor sample_period_s must be > 0, got {sample_period_s!r}")


_NOISE_BLOCK = 4096
"""Samples of noise drawn at once per refill of SensorBank's buffer."""

DEFAULT_NOISE_MEMORY_BYTES = 64 * 2**20
"""BatchSensorBank's budget for pre-drawn noise (larger chunks mean fewer draws per stream)."""

Num = Any  # a Python float or a numpy array
Quantize = Callable[[float], float]


def lowpass_step(a: Num, b: Num, y_prev: Num, x: Num) -> Num:
    """One sample of the discrete low-pass: a y[k-1] + b x[k], with b = 1 - a. Floats, or
    arrays: then ``y_prev`` (the filter's state) is updated in place and returned."""
    y_prev *= a
    y_prev += b * x
    return y_prev


def noise_terms(bias: Num, noise_std: Num, normals: Num) -> Num:
    """What a sensor adds to its filtered value: bias + noise_std * N(0, 1), channel unit."""
    return bias + noise_std * normals


class NoiseStream:
    """The standard normals of one seed: numpy's default_rng(seed), four per sample in
    SENSOR_CHANNELS order, drawn in blocks of any size (the sequence does not depend on them)."""

    __slots__ = ("_rng", "seed")

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self._rng = np.random.default_rng(seed)

    def draw(self, n_samples: int, out: FloatArray | None = None) -> FloatArray:
        """The normals of the next n_samples samples, shape (n_samples, 4) (into ``out``)."""
        if out is None:
            out = np.empty((n_samples, 4))
        self._rng.standard_normal(out=out.reshape(-1))
        return out


def _channel_constants(
    params: SensorParams, sample_period_s: float
) -> tuple[list[float], list[float], list[float], list[float]]:
    """Filter pole a, gain b = 1 - a, bias and noise std of the four channels."""
    _check_period(sample_period_s)
    chans = params.channels()
    a = [lowpass_coefficient(c.bandwidth_hz, sample_period_s) for c in chans]
    return a, [1.0 - x for x in a], [c.bias for c in chans], [c.noise_std for c in chans]


class SensorBank:
    """Scalar sensor models for one quarter car, called once per sample period.

    params: the four channels. sample_period_s: sampling period T in s. seed: seed of the
    noise stream (:class:`NoiseStream`). quantizers: optional (body accel, wheel accel, wheel
    load, spring travel) functions applied to the outputs last, e.g. the DBC quantization of
    the bus (Quantizer.function).
    """

    __slots__ = (
        "_a0",
        "_a1",
        "_a2",
        "_a3",
        "_b0",
        "_b1",
        "_b2",
        "_b3",
        "_bias",
        "_pos",
        "_primed",
        "_quantize",
        "_std",
        "_stream",
        "_terms",
        "_y0",
        "_y1",
        "_y2",
        "_y3",
        "params",
        "sample_period_s",
        "seed",
    )

    def __init__(
        self,
        params: SensorParams,
        sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
        seed: int = 0,
        quantizers: tuple[Quantize, Quantize, Quantize, Quantize] | None = None,
    ) -> None:
        a, b, bias, std = _channel_constants(params, sample_period_s)
        self.params = params
        self.sample_period_s = sample_period_s
        self.seed = seed
        self._a0, self._a1, self._a2, self._a3 = a
        self._b0, self._b1, self._b2, self._b3 = b
        self._bias = np.array(bias)
        self._std = np.array(std)
        self._quantize = quantizers
        self.reset()

    def reset(self) -> None:
        """Forget the filter state and restart the noise stream from the seed."""
        self._stream = NoiseStream(self.seed)
        self._terms: list[float] = []
        self._pos = 0
        self._primed = False
        self._y0 = self._y1 = self._y2 = self._y3 = 0.0

    def _next_terms(self) -> list[float]:
        """The noise terms of the next block of samples, flat in sample-major order."""
        normals = self._stream.draw(_NOISE_BLOCK)
        terms: list[float] = noise_terms(self._bias, self._std, normals).ravel().tolist()
        return terms

    def measure(
        self,
        body_accel_mps2: float,
        wheel_accel_mps2: float,
        wheel_load_n: float,
        spring_travel_m: float,
    ) -> SensorSample:
        """One sample of the four sensors from the true values (SI units)."""
        if self._primed:
            f = lowpass_step
            y0 = self._y0 = f(self._a0, self._b0, self._y0, body_accel_mps2)
            y1 = self._y1 = f(self._a1, self._b1, self._y1, wheel_accel_mps2)
            y2 = self._y2 = f(self._a2, self._b2, self._y2, wheel_load_n)
            y3 = self._y3 = f(self._a3, self._b3, self._y3, spring_travel_m)
        else:
            y0 = self._y0 = body_accel_mps2
            y1 = self._y1 = wheel_accel_mps2
            y2 = self._y2 = wheel_load_n
            y3 = self._y3 = spring_travel_m
            self._primed = True
        # Noise terms come in blocks from numpy (random.gauss per value costs ~1.5 us).
        pos = self._pos
        terms = self._terms
        if pos >= len(terms):
            terms = self._terms = self._next_terms()
            pos = 0
        self._pos = pos + 4
        y0 += terms[pos]
        y1 += terms[pos + 1]
        y2 += terms[pos + 2]
        y3 += terms[pos + 3]
        if y2 < 0.0:  # a load cell cannot pull
            y2 = 0.0
        q = self._quantize
        if q is not None:
            return _new_tuple(SensorSample, (q[0](y0), q[1](y1), q[2](y2), q[3](y3)))
        return _new_tuple(SensorSample, (y0, y1, y2, y3))


_new_tuple = tuple.__new__  # a NamedTuple from a tuple without its Python-level __new__


class SensorBatch(NamedTuple):
    """Sensor outputs of a batch of B quarter cars, arrays of shape (B,), SI units."""

    body_accel_mps2: FloatArray
    wheel_accel_mps2: FloatArray
    wheel_load_n: FloatArray
    spring_travel_m: FloatArray


class BatchChannelBank:
    """A bank of sensor channels (first-order low-pass, then bias and white noise, load cells
    clipped at 0 N, then an optional quantizer) over B lanes, lane b bit for bit a scalar bank
    of seed ``seeds[b]`` (lanes of one seed share one stream, as two scalar banks of that seed
    would draw the same noise): the batch twin of :class:`SensorBank` and of
    rt_plant.full_car_sensors.FullCarSensorBank.

    ``constants``: (a, b, bias, std) per channel (:func:`lowpass_step`, :func:`noise_terms`);
    ``load_rows``: the rows that are load cells; ``quantize``: optional ArrayQuantizer of the
    channels (rows) applied last, e.g. the DBC quantization of the bus. Noise is drawn ahead in
    chunks of ``chunk_samples`` samples.
    """

    __slots__ = (
        "_a",
        "_b",
        "_bias",
        "_chunk",
        "_identity",
        "_load_rows",
        "_noisy",
        "_pos",
        "_primed",
        "_quantize",
        "_seed_index",
        "_std",
        "_streams",
        "_terms",
        "_unique",
        "_y",
        "batch_size",
        "seeds",
    )

    def __init__(
        self,
        constants: tuple[list[float], list[float], list[float], list[float]],
        seeds: Sequence[int],
        quantize: ArrayQuantizer | None,
        load_rows: slice,
        chunk_samples: int,
    ) -> None:
        if len(seeds) == 0:
            raise ConfigError(f"{type(self).__name__} needs at least one seed (one per lane)")
        a, b, bias, std = constants
        self.seeds = tuple(seeds)
        self.batch_size = len(self.seeds)
        self._a = np.array(a).reshape(-1, 1)
        self._b = np.array(b).reshape(-1, 1)
        self._bias = np.array(bias).reshape(1, -1, 1)
        self._std = np.array(std).reshape(1, -1, 1)
        self._noisy = any(std)
        self._quantize = quantize
        self._load_rows = load_rows
        self._unique = sorted(set(self.seeds))
        position = {s: i for i, s in enumerate(self._unique)}
        self._seed_index = np.array([position[s] for s in self.seeds], dtype=np.intp)
        # Streams in lane order already (seeds 0..B-1, say): no gather needed.
        self._identity = self._unique == list(self.seeds)
        self._chunk = chunk_samples
        self._streams: list[NoiseStream] = []
        self.reset()

    def reset(self) -> None:
        """Forget the filter states and restart every noise stream from its seed."""
        self._streams = [NoiseStream(s) for s in self._unique]
        self._terms: FloatArray = self._bias  # (samples, channels, 1 or B) once noise is drawn
        self._pos = 1  # the first noisy sample draws the first chunk
        self._primed = False
        self._y: FloatArray = np.zeros((len(self._a), self.batch_size))

    def _next_terms(self) -> FloatArray:
        """noise_terms of the next chunk of samples, shape (chunk, channels, 1 or B)."""
        n = self._chunk
        normals = np.empty((len(self._streams), n, len(self._a)))
        for i, stream in enumerate(self._streams):
            stream.draw(n, out=normals[i])
        if len(self._streams) > 1 and not self._identity:
            normals = normals[self._seed_index]
        per_lane = normals.transpose(1, 2, 0)  # (chunk, channels, 1 or B)
        return np.ascontiguousarray(noise_terms(self._bias, self._std, per_lane))

    def measure_block(self, x: npt.ArrayLike) -> FloatArray:
        """One sample from the true values as (channels, B) rows (SI units); returns the
        measured (and quantized) values as a new (channels, B) array."""
        if self._primed:
            self._y = lowpass_step(self._a, self._b, self._y, x)
        else:
            self._y = np.array(x, dtype=np.float64)
            self._primed = True
        if self._noisy:
            if self._pos >= self._terms.shape[0]:
                self._terms = self._next_terms()
                self._pos = 0
            term = self._terms[self._pos]
            self._pos += 1
        else:
            term = self._terms[0]
        out: FloatArray = self._y + term
        loads = out[self._load_rows]
        np.maximum(loads, 0.0, out=loads)  # a load cell cannot pull
        if self._quantize is not None:
            out = self._quantize(out, out=out)
        return out


class BatchSensorBank(BatchChannelBank):
    """:class:`SensorBank` over B quarter cars (:class:`BatchChannelBank`), channels in
    SENSOR_CHANNELS order. Noise is drawn ahead in chunks of samples within
    ``noise_memory_bytes``, but never more than ``max_samples`` (the run's length) at once.
    """

    __slots__ = ("params", "sample_period_s")

    def __init__(
        self,
        params: SensorParams,
        sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
        seeds: Sequence[int] = (0,),
        quantize: ArrayQuantizer | None = None,
        *,
        noise_memory_bytes: int = DEFAULT_NOISE_MEMORY_BYTES,
        max_samples: int | None = None,
    ) -> None:
        constants = _channel_constants(params, sample_period_s)
        self.params = params
        self.sample_period_s = sample_period_s
        unique = len(set(seeds))
        cols = 1 if unique == 1 else len(seeds)
        per_sample = 8 * 4 * 2 * max(cols, unique, 1)  # normals and terms
        chunk = max(1, min(max_samples or _NOISE_BLOCK, noise_memory_bytes // per_sample))
        super().__init__(constants, seeds, quantize, slice(2, 3), chunk)

    def measure(
        self,
        body_accel_mps2: npt.ArrayLike,
        wheel_accel_mps2: npt.ArrayLike,
        wheel_load_n: npt.ArrayLike,
        spring_travel_m: npt.ArrayLike,
    ) -> SensorBatch:
        """:meth:`measure_block` with the four channels given apart (arrays of shape (B,))."""
        x = np.empty((4, self.batch_size))
        x[0], x[1], x[2], x[3] = body_accel_mps2, wheel_accel_mps2, wheel_load_n, spring_travel_m
        return SensorBatch(*self.measure_block(x))
