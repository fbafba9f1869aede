"""The full car's sensors as a CDC system has them, with the quarter car's channel models
(:mod:`rt_plant.sensors`: first-order bandwidth by pole mapping, bias, white noise, load cells
clamped at 0, optional quantization last) and its kernels (:func:`rt_plant.sensors.lowpass_step`,
:func:`rt_plant.sensors.noise_terms`, :class:`rt_plant.sensors.NoiseStream`).

Fifteen channels, in FULL_CAR_SENSOR_CHANNELS order:

* three body accelerometers (m/s^2, vertical): over the front-left, front-right and rear-left
  wheels (production CDC systems put two on the front strut domes and one at the rear; three
  non-collinear points fix heave, pitch and roll, see
  :func:`controller.full_car.modal_from_three` for the inversion); each reads the body point's
  acceleration z'' - x theta'' + y phi'' (:func:`rt_plant.full_car.point_acceleration`) with the
  body accelerometer model of the profile;
* four wheel accelerometers (m/s^2), FL, FR, RL, RR, the wheel accelerometer model;
* four spring-travel (height) sensors (m, > 0 rebound), the spring-travel model;
* four wheel loads (N, static load included: bench truth, a real car has none), the load-cell
  model.

:class:`FullCarSensorBank` is the scalar form (Python floats), :class:`BatchFullCarSensorBank`
its twin over B cars ((15, B) arrays): lane b with seed s equals the scalar bank with seed s
bit for bit (the same normals, fifteen per sample in channel order, from NoiseStream(s)).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError
from bench.contract.quantize import ArrayQuantizer
from rt_plant.sensors import (
    DEFAULT_SAMPLE_PERIOD_S,
    BatchChannelBank,
    NoiseStream,
    SensorParams,
    lowpass_coefficient,
    lowpass_step,
    noise_terms,
)

__all__ = [
    "BODY_SENSOR_CORNERS",
    "FULL_CAR_SENSOR_CHANNELS",
    "N_SENSOR_CHANNELS",
    "BatchFullCarSensorBank",
    "FullCarSensorBank",
    "channel_kinds",
]

FloatArray = npt.NDArray[np.float64]
Quantize = Callable[[float], float]

BODY_SENSOR_CORNERS = (0, 1, 2)
"""The body accelerometers sit over these corners (FL, FR, RL)."""
_CORNERS = ("fl", "fr", "rl", "rr")
FULL_CAR_SENSOR_CHANNELS: tuple[str, ...] = (
    *(f"body_accel_{_CORNERS[i]}" for i in BODY_SENSOR_CORNERS),
    *(f"wheel_accel_{c}" for c in _CORNERS),
    *(f"spring_travel_{c}" for c in _CORNERS),
    *(f"wheel_load_{c}" for c in _CORNERS),
)
"""Channel names in measurement order."""
N_SENSOR_CHANNELS = len(FULL_CAR_SENSOR_CHANNELS)
LOAD_CHANNELS = slice(11, 15)
"""The wheel-load channels (clamped at 0: a load cell cannot pull)."""
_NOISE_BLOCK = 2048


def channel_kinds() -> tuple[str, ...]:
    """The quarter-car channel model (a field of SensorParams) of each of the 15 channels."""
    return ("body_accel",) * 3 + ("wheel_accel",) * 4 + ("spring_travel",) * 4 + ("wheel_load",) * 4


def _constants(
    params: SensorParams, period_s: float
) -> tuple[list[float], list[float], list[float], list[float]]:
    if not period_s > 0.0:
        raise ConfigError(f"sensor sample_period_s must be > 0, got {period_s!r}")
    chans = [getattr(params, kind) for kind in channel_kinds()]
    a = [lowpass_coefficient(c.bandwidth_hz, period_s) for c in chans]
    return a, [1.0 - x for x in a], [c.bias for c in chans], [c.noise_std for c in chans]


class FullCarSensorBank:
    """Scalar sensors of one full car, called once per sample period with the 15 true values
    (SI units, channel order); ``quantizers``: optional 15 functions applied last."""

    __slots__ = (
        "_a",
        "_b",
        "_bias",
        "_pos",
        "_primed",
        "_quantize",
        "_std",
        "_stream",
        "_terms",
        "_y",
        "params",
        "sample_period_s",
        "seed",
    )

    def __init__(
        self,
        params: SensorParams,
        sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
        seed: int = 0,
        quantizers: Sequence[Quantize] | None = None,
    ) -> None:
        a, b, bias, std = _constants(params, sample_period_s)
        if quantizers is not None and len(quantizers) != N_SENSOR_CHANNELS:
            raise ConfigError(f"the full car's sensors need {N_SENSOR_CHANNELS} quantizers")
        self.params = params
        self.sample_period_s = sample_period_s
        self.seed = seed
        self._a, self._b = a, b
        self._bias = np.array(bias)
        self._std = np.array(std)
        self._quantize = tuple(quantizers) if quantizers is not None else None
        self.reset()

    def reset(self) -> None:
        """Forget the filter states and restart the noise stream from the seed."""
        self._stream = NoiseStream(self.seed)
        self._terms: list[float] = []
        self._pos = 0
        self._primed = False
        self._y = [0.0] * N_SENSOR_CHANNELS

    def measure(self, true_values: Sequence[float]) -> list[float]:
        """One sample of the 15 channels from the true values (channel order, SI units)."""
        if self._primed:
            f = lowpass_step
            a, b, y = self._a, self._b, self._y
            for i in range(N_SENSOR_CHANNELS):
                y[i] = f(a[i], b[i], y[i], true_values[i])
        else:
            self._y = [float(v) for v in true_values]
            self._primed = True
        pos = self._pos
        terms = self._terms
        if pos >= len(terms):
            normals = self._stream.draw(
                _NOISE_BLOCK, out=np.empty((_NOISE_BLOCK, N_SENSOR_CHANNELS))
            )
            terms = self._terms = noise_terms(self._bias, self._std, normals).ravel().tolist()
            pos = 0
        self._pos = pos + N_SENSOR_CHANNELS
        out = [y + t for y, t in zip(self._y, terms[pos : pos + N_SENSOR_CHANNELS], strict=True)]
        for i in range(LOAD_CHANNELS.start, LOAD_CHANNELS.stop):
            if out[i] < 0.0:  # a load cell cannot pull
                out[i] = 0.0
        q = self._quantize
        if q is not None:
            return [q[i](v) for i, v in enumerate(out)]
        return out


class BatchFullCarSensorBank(BatchChannelBank):
    """:class:`FullCarSensorBank` over B cars (rt_plant.sensors.BatchChannelBank), lane b bit
    for bit a scalar bank of seed ``seeds[b]``; ``quantize``: optional ArrayQuantizer of the 15
    channels (rows); noise drawn ahead ``chunk_samples`` samples at a time."""

    __slots__ = ("params",)

    def __init__(
        self,
        params: SensorParams,
        sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
        seeds: Sequence[int] = (0,),
        quantize: ArrayQuantizer | None = None,
        *,
        chunk_samples: int = 512,
    ) -> None:
        self.params = params
        constants = _constants(params, sample_period_s)
        super().__init__(constants, seeds, quantize, LOAD_CHANNELS, chunk_samples)
