"""`bench report`: a recording written frame by frame from a SIL run (PLANT_TRUTH, sensor,
damper and status frames, BENCH_CTRL changes) gives that run's figures per strategy segment,
in .log and .blf; without PLANT_TRUTH it says the figures come from sensor frames; a SIL
result folder reports its own metrics; plots and report.md are written."""

from __future__ import annotations

import json
from pathlib import Path

import can
import numpy as np
import pytest

from bench.analysis.loading import load_runs
from bench.analysis.runs import SOURCE_SENSORS, SOURCE_TRUTH
from bench.analysis.segments import segments
from bench.cli import main
from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.contract.protocol import Command
from bench.sim.config import SilConfig
from bench.sim.events import ParamChange, StrategyChange
from bench.sim.loop import SilResult, run_sil
from controller.strategies import STRATEGY_IDS

DB = load_database()
T0 = 1_700_000_000.0
SWITCH_S = 5.0


@pytest.fixture(scope="module")
def sil() -> SilResult:
    return run_sil(
        SilConfig(duration_s=9.0, settle_s=2.0),
        "skyhook",
        events=[ParamChange(3.0, "minimax.lead_s", 0.02), StrategyChange(SWITCH_S, "minimax")],
    )


class _Codec(FrameCodec):
    """FrameCodec that fills the signals a test leaves out with 0 (multiplexed: of its page)."""

    def encode(self, values: dict[str, float], counter: int | None = None) -> can.Message:
        mux = {s.name for s in self.message.signals if s.multiplexer_ids}
        full = {
            s.name: 0.0
            for s in self.message.signals
            if s.name not in ("Crc", "Counter") and s.name not in mux
        }
        return super().encode({**full, **values}, counter)


def write_recording(result: SilResult, path: Path, truth: bool = True) -> None:
    """The frames the bench would put on the bus for this run, at ideal times."""
    codecs = {
        n: _Codec(DB, n)
        for n in (signals.PLANT_TRUTH, signals.SENS_ACCEL, signals.SENS_LOAD_TRAVEL,
                  signals.DAMPER_CMD, signals.DAMPER_STATE, signals.BENCH_CTRL,
                  signals.PLANT_STATUS)
    }  # fmt: skip
    assert result.damper_state is not None and result.strategy_id is not None
    logger = can.Logger(str(path))
    period = 2
    status_page = 0
    for k in range(result.time_s.size // period):
        i = k * period
        t = T0 + k * 0.002
        frames = [
            (t - 2e-4, codecs[signals.DAMPER_STATE].encode(
                {"Current": result.current_a[i], "DamperState": int(result.damper_state[i]),
                 "TargetCurrent": 0.0, "EchoCmdCounter": 0, "EchoSensorCounter": 0}, k % 16)),
            (t - 1e-4, codecs[signals.DAMPER_CMD].encode(
                {"PwmDuty": 0.0, "Strategy": int(result.strategy_id[i]),
                 "EchoSensorCounter": 0}, k % 16)),
            (t, codecs[signals.SENS_ACCEL].encode(
                {"BodyAccel": result.body_accel_mps2[i], "WheelAccel": 0.0}, k % 16)),
            (t + 1e-5, codecs[signals.SENS_LOAD_TRAVEL].encode(
                {"WheelLoad": result.wheel_load_n[i], "SpringTravel": result.spring_travel_m[i]},
                k % 16)),
        ]  # fmt: skip
        if truth:
            frames.append((t + 2e-5, codecs[signals.PLANT_TRUTH].encode(
                {"BodyAccel": result.body_accel_mps2[i], "WheelLoad": result.wheel_load_n[i],
                 "SpringTravel": result.spring_travel_m[i],
                 "LiftedOff": int(result.wheel_load_n[i] <= 0)}, k % 16)))  # fmt: skip
        if k % 50 == 0:
            page = status_page % 4
            status_page += 1
            values: dict[str, float] = {"Page": page, "NodeState": 1, "Flags": 0}
            pages: list[dict[str, float]] = [
                {"StepCount": i, "Overruns": k // 500},
                {"LatenessMax": 300.0 + k % 7, "LatenessP99": 120.0, "RxErrors": 0},
                {"AckCounter": 0, "AckResult": 1, "Strategy": 2, "AckParamId": 0},
                {"TurnaroundP50": 2.0, "TurnaroundP99": 3.1, "TurnaroundMax": 4.0},
            ]
            values.update(pages[page])
            frames.append((t + 5e-4, codecs[signals.PLANT_STATUS].encode(values)))
        if i == 3000:
            ctrl = codecs[signals.BENCH_CTRL].encode(
                {"Command": Command.SET_PARAM, "ParamId": DB.param_ids["minimax.lead_s"],
                 "ParamValue": 0.02}, 3)  # fmt: skip
            frames += [(t - 0.01, ctrl), (t - 0.005, ctrl)]  # a resend is one change
        if i == int(SWITCH_S * 1000):
            frames.append(
                (
                    t - 0.01,
                    codecs[signals.BENCH_CTRL].encode(
                        {"Command": Command.SET_STRATEGY, "Strategy": STRATEGY_IDS["minimax"]}, 4
                    ),
                )
            )
        for ts, msg in sorted(frames, key=lambda f: f[0]):
            msg.timestamp = ts
            logger(msg)
    logger.stop()


STATIC_LOAD_N = (380.0 + 31.0) * 9.81
"""(m_B + m_W) g of Table I, written out: the reference below takes nothing from the bench."""


def _wk_response(f_hz: np.ndarray) -> np.ndarray:
    """ISO 2631-1 Wk, the analog weighting (complex), from the standard's formulas."""
    s = 2j * np.pi * f_hz

    def w(hz: float) -> float:
        return 2.0 * np.pi * hz

    q = 1.0 / np.sqrt(2.0)
    hh = s**2 / (s**2 + w(0.4) * s / q + w(0.4) ** 2)
    hl = w(100.0) ** 2 / (s**2 + w(100.0) * s / q + w(100.0) ** 2)
    ht = (1 + s / w(12.5)) / (1 + s / (0.63 * w(12.5)) + s**2 / w(12.5) ** 2)
    hs = ((1 + s / (0.91 * w(2.37)) + s**2 / w(2.37) ** 2) * (w(2.37) / w(3.35)) ** 2
          / (1 + s / (0.91 * w(3.35)) + s**2 / w(3.35) ** 2))  # fmt: skip
    return hh * hl * ht * hs


def reference(result: SilResult, settle_s: float = 2.0, switch_settle_s: float = 1.0) -> list:
    """The figures of each strategy segment, straight from the SIL arrays at the sensor
    instants with numpy: the independent side of the comparison (the report goes through
    bench.analysis; this does not). Segment i: its samples from settle_s (the first) or from
    switch_settle_s after its switch. Wk: the spectrum of the whole record times the analog
    weighting (the bench filters causally with a bilinear digital filter)."""
    assert result.strategy_id is not None and result.damper_state is not None
    a = result.body_accel_mps2[::2]
    load = result.wheel_load_n[::2]
    travel = result.spring_travel_m[::2]
    current = result.current_a[::2]
    state = result.damper_state[::2]
    sid = result.strategy_id[::2]
    t = np.arange(a.size) / 500.0
    weighted = np.fft.irfft(np.fft.rfft(a) * _wk_response(np.fft.rfftfreq(a.size, 0.002)), a.size)
    starts = np.concatenate(([0], np.flatnonzero(np.diff(sid) != 0) + 1))
    out = []
    for k, i0 in enumerate(starts):
        i1 = starts[k + 1] if k + 1 < len(starts) else sid.size
        m = np.zeros(sid.size, dtype=bool)
        m[i0:i1] = t[i0:i1] >= (settle_s if k == 0 else t[i0] + switch_settle_s)
        out.append({
            "body_accel_rms_mps2": np.sqrt(np.mean(a[m] ** 2)),
            "body_accel_wk_rms_mps2": np.sqrt(np.mean(weighted[m] ** 2)),
            "wheel_load_std_n": np.std(load[m]),
            "wheel_load_std_rel": np.std(load[m]) / STATIC_LOAD_N,
            "wheel_load_min_n": np.min(load[m]),
            "liftoff_share": np.mean(load[m] <= 0.0),
            "spring_travel_rms_m": np.sqrt(np.mean(travel[m] ** 2)),
            "spring_travel_peak_m": np.max(np.abs(travel[m])),
            "hard_share": np.mean(current[m] < 0.8),
            "failsafe_share": np.mean(state[m] == 3),
            "duration_s": m.sum() / 500.0,
        })  # fmt: skip
    return out


WK_REL = 5e-3
"""The Wk-weighted RMS against the reference's: its FFT weighting against the bench's causal
bilinear filter differ by 0.115 % (skyhook segment) and 0.007 % (MiniMax) on this run
(deterministic), besides the DBC quantization; 0.5 % is 4x that, and the unweighted RMS (0.33
against 0.6 m/s2 here) or a Wk with a corner moved by 10 % fails."""


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_recording_report_equals_the_run_it_records(
    sil: SilResult, tmp_path: Path, suffix: str
) -> None:
    path = tmp_path / f"run{suffix}"
    write_recording(sil, path)
    runs, settle = load_runs(path, DB)
    assert settle is None and len(runs) == 1
    run = runs[0]
    assert run.source == SOURCE_TRUTH
    assert run.time_s.size == 4500 and run.time_s[-1] == pytest.approx(8.998)
    got = segments(run, 2.0, 1.0)
    want = reference(sil)
    assert [s.strategy for s in got] == ["skyhook", "minimax"]
    assert got[1].start_s == pytest.approx(SWITCH_S)
    for g, w in zip(got, want, strict=True):
        assert set(g.metrics) == set(w), set(g.metrics) ^ set(w)
        for key, value in w.items():
            # DBC quantization: 0.002 m/s2, 0.5 N, 0.01 mm.
            rel = WK_REL if key == "body_accel_wk_rms_mps2" else 2e-3
            assert g.metrics[key] == pytest.approx(value, rel=rel, abs=1e-3), key
    assert got[0].timing["plant_lateness_max_us"] == 306
    assert got[0].timing["turnaround_p99_ms"] == pytest.approx(3.1)
    changes = [(c.kind, c.name, c.value) for c in run.changes]
    assert changes == [
        ("param", "minimax.lead_s", pytest.approx(0.02)),
        ("strategy", "strategy", "minimax"),
    ]
    assert run.changes[0].t_s == pytest.approx(2.99, abs=1e-4)


def test_without_truth_frames_the_report_uses_sensor_frames(sil: SilResult, tmp_path: Path) -> None:
    path = tmp_path / "sensors.log"
    write_recording(sil, path, truth=False)
    (run,), _ = load_runs(path, DB)
    assert run.source == SOURCE_SENSORS
    seg = segments(run, 2.0, 1.0)[0]
    want = reference(sil)[0]
    assert seg.metrics["body_accel_rms_mps2"] == pytest.approx(
        want["body_accel_rms_mps2"], rel=2e-3
    )


def test_bench_report_of_a_recording_writes_plots_and_summary(
    sil: SilResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "run.blf"
    write_recording(sil, path)
    out = tmp_path / "rep"
    assert main(["report", str(path), "--out", str(out), "--settle", "2"]) == 0
    text = capsys.readouterr().out
    assert "from plant truth (PLANT_TRUTH frames)" in text
    assert "skyhook" in text and "minimax" in text and "minimax.lead_s" in text
    for name in ("fig3_body_accel.png", "fig4_wheel_load.png", "psd_body_accel.png",
                 "damper_state.png", "report.md", "report.json"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    md = (out / "report.md").read_text()
    assert "![psd_body_accel](psd_body_accel.png)" in md and "minimax.lead_s" in md
    data = json.loads((out / "report.json").read_text())
    assert [s["strategy"] for s in data["segments"]] == ["skyhook", "minimax"]


def test_bench_report_of_a_sil_folder_gives_the_sil_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "sil"
    args = ["sil", "--strategies", "passive_soft,skyhook", "--duration", "6", "--out", str(folder)]
    assert main([*args, "--no-plots"]) == 0
    capsys.readouterr()
    assert main(["report", str(folder / "metrics.json"), "--no-plots"]) == 0
    assert "SIL (true plant outputs" in capsys.readouterr().out
    (_soft, sky), settle = load_runs(folder)
    assert settle == 3.0
    expected = run_sil(SilConfig(duration_s=6.0), "skyhook").metrics
    got = segments(sky, settle, 1.0)[0].metrics
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key  # CSV: 6 digits
    assert np.isnan(got["failsafe_share"])  # bench sil writes no DamperState
