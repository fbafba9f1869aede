"""The full car's controller: the rigid-body inversion of three accelerometers, the modal
skyhook, per-corner laws with their own states, and the batch twin bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract.errors import ConfigError
from bench.contract.signals import IdealState
from controller.batch import BatchIdealState
from controller.core import ControllerParams, with_param
from controller.full_car import (
    MODAL_SKYHOOK,
    BatchFullCarController,
    FullCarController,
    FullCarControllerParams,
    FullCarIdeal,
    corner_from_three,
    modal_from_three,
    nominal_positions,
)


def test_three_accelerometers_give_the_rigid_body_at_every_corner() -> None:
    corners = nominal_positions()
    modal = np.array([0.3, -0.2, 0.5])  # z'', theta'', phi''
    at = np.array([[1.0, -x, y] for x, y in corners]) @ modal
    assert modal_from_three(corners[:3]) @ at[:3] == pytest.approx(modal)
    assert corner_from_three(corners, corners[:3]) @ at[:3] == pytest.approx(at)


def test_collinear_accelerometers_are_refused() -> None:
    with pytest.raises(ConfigError, match="non-collinear"):
        modal_from_three([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)])


def test_each_corner_has_its_own_state_and_static_load() -> None:
    ctrl = FullCarController(FullCarControllerParams(strategy="minimax"))
    loads = [c.params.minimax.static_load_n for c in ctrl.cores]
    assert loads[0] == loads[1] > loads[2] == loads[3]
    sample = [0.0] * 11 + [4404.69, 4404.69, 3000.0, 3659.13]
    for _ in range(20):
        ctrl.step(sample)
    requests = [c.request for c in ctrl.cores]
    assert requests[2] == 1.0 and requests[0] == requests[1] == requests[3] == 0.0


def test_modal_skyhook_with_unit_gains_is_skyhook_on_the_rigid_body_velocity() -> None:
    ideal_params = ControllerParams(ideal_state=True)

    ctrl = FullCarController(FullCarControllerParams(base=ideal_params, strategy=MODAL_SKYHOOK))
    corners = nominal_positions()
    modal_v = (0.1, 0.05, -0.2)
    v_body = [modal_v[0] - x * modal_v[1] + y * modal_v[2] for x, y in corners]
    v_rel = [0.3, -0.3, 0.2, -0.1]
    ideal = FullCarIdeal(
        [IdealState(vb, vb - vr, vr, 0.0, 4000.0) for vb, vr in zip(v_body, v_rel, strict=True)],
        modal_v,
    )
    duties = ctrl.step([0.0] * 15, ideal)
    assert duties == [0.0 if vb * vr >= 0 else 100.0 for vb, vr in zip(v_body, v_rel, strict=True)]


@pytest.mark.parametrize("ideal_state", [False, True])
def test_batch_equals_scalar_controllers_bit_for_bit(ideal_state: bool) -> None:
    base = ControllerParams(ideal_state=ideal_state)
    names = ["skyhook", MODAL_SKYHOOK, "minimax", "switching", "hybrid", MODAL_SKYHOOK]
    params = [FullCarControllerParams(base=base, strategy=n) for n in names]
    params.append(
        FullCarControllerParams(
            base=base, corner_strategies=("skyhook", "groundhook", MODAL_SKYHOOK, "add")
        )
    )
    batch = BatchFullCarController(params)
    scalars = [FullCarController(p) for p in params]
    rng = np.random.default_rng(4)

    b = len(params)
    for _ in range(200):
        measured = rng.normal(size=(15, b))
        measured[11:15] = 4000.0 + 800.0 * measured[11:15]
        truth = rng.normal(size=(5, 4, b))
        modal = rng.normal(size=(3, b))
        ideal = None
        if ideal_state:
            lanes = BatchIdealState(*(truth[j].reshape(-1) for j in range(5)))
            ideal = (lanes, modal)
        got = batch.step(measured, ideal)
        for car, ctrl in enumerate(scalars):
            one = None
            if ideal_state:
                states = [
                    IdealState(*(float(truth[j, i, car]) for j in range(5))) for i in range(4)
                ]
                one = FullCarIdeal(states, tuple(float(v) for v in modal[:, car]))
            assert list(got[:, car]) == ctrl.step(list(measured[:, car]), one)


def test_unknown_strategy_is_refused() -> None:
    with pytest.raises(ConfigError, match="unknown strategy"):
        FullCarControllerParams(strategy="flyhook")


def _ideal_samples(n: int, seed: int) -> list[FullCarIdeal]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        v = rng.normal(0.0, 0.2, size=(4, 3))
        states = [IdealState(a, a - b, b, 0.0, 4000.0 + 500 * c) for a, b, c in v]
        out.append(FullCarIdeal(states, tuple(float(x) for x in rng.normal(0.0, 0.1, 3))))
    return out


def test_a_strategy_change_puts_one_law_on_all_four_corners() -> None:
    ideal = ControllerParams(ideal_state=True)
    samples = _ideal_samples(60, seed=3)
    changed = FullCarController(
        FullCarControllerParams(base=ideal, corner_strategies=("minimax",) * 2 + ("skyhook",) * 2)
    )
    modal = FullCarController(FullCarControllerParams(base=ideal, strategy=MODAL_SKYHOOK))
    for one in samples[:20]:
        changed.step([0.0] * 15, one)
        modal.step([0.0] * 15, one)
    changed.set_strategy(MODAL_SKYHOOK)
    assert changed.params.strategies == (MODAL_SKYHOOK,) * 4
    for one in samples[20:]:  # the modal law keeps no state of its own: equal from here on
        assert changed.step([0.0] * 15, one) == modal.step([0.0] * 15, one)
    changed.set_strategy("passive_soft")
    assert changed.step([0.0] * 15, samples[0]) == [100.0] * 4
    with pytest.raises(ConfigError, match="unknown strategy"):
        changed.set_strategy("flyhook")
    assert changed.params.strategies == ("passive_soft",) * 4


@pytest.mark.parametrize(
    ("name", "value"),
    [("skyhook.deadband_mps", 0.15), ("estimator.body_highpass_hz", 0.6), ("minimax.lead_s", 0.02)],
)
@pytest.mark.parametrize("strategy", [MODAL_SKYHOOK, "skyhook", "minimax"])
def test_a_runtime_parameter_equals_a_controller_built_with_it(
    strategy: str, name: str, value: float
) -> None:
    """Set before the first sample, the change reaches every corner core and the modal law's
    own estimators: the run equals one of a controller calibrated with that value."""
    set_later = FullCarController(FullCarControllerParams(strategy=strategy))
    set_later.set_param(name, value)
    calibrated = with_param(ControllerParams(), name, value)
    built = FullCarController(FullCarControllerParams(base=calibrated, strategy=strategy))
    assert set_later.get_param(name) == pytest.approx(value)
    rng = np.random.default_rng(7)
    for _ in range(400):
        measured = list(rng.normal(0.0, 1.0, 15))
        measured[11:] = [4400.0 + 300.0 * x for x in measured[11:]]
        assert set_later.step(measured) == built.step(measured)


def test_a_bad_runtime_parameter_changes_nothing() -> None:
    ctrl = FullCarController(FullCarControllerParams(strategy=MODAL_SKYHOOK))
    with pytest.raises(ConfigError):
        ctrl.set_param("skyhook.deadband_mps", -1.0)
    with pytest.raises(ConfigError, match="unknown controller parameter"):
        ctrl.set_param("ecu.lag_tau_s", 0.01)
    with pytest.raises(ConfigError, match="unknown controller parameter"):
        ctrl.get_param("road.amplitude_m")
    assert ctrl.get_param("skyhook.deadband_mps") == 0.0
    assert all(c.params.skyhook.deadband_mps == 0.0 for c in ctrl.cores)


def test_an_external_request_overrides_its_own_corner_only() -> None:
    """WHEEL_LOAD_REQUEST4 per corner: RR raised, FL lowered, FR and RL left to MiniMax; each
    corner equals a quarter-car core given the same request."""
    ctrl = FullCarController(FullCarControllerParams(strategy="minimax"))
    alone = FullCarController(FullCarControllerParams(strategy="minimax"))
    rng = np.random.default_rng(11)
    requests = [-1, 0, 0, 1]
    seen = set()
    for _ in range(300):
        measured = list(rng.normal(0.0, 1.0, 15))
        measured[11:] = [4400.0 + 900.0 * x for x in measured[11:]]
        ctrl.step(measured, None, requests)
        alone.step(measured)
        assert ctrl.cores[0].request == -1.0 and ctrl.cores[3].request == 1.0
        for i in (1, 2):  # their own request, as without any external one
            assert ctrl.cores[i].request == alone.cores[i].request
            seen.add(ctrl.cores[i].request)
    assert {-1.0, 1.0} <= seen  # MiniMax's own request took both signs there
