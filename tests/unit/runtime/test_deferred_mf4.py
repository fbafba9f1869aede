"""bench.runtime.deferred_mf4: the entry points start without asammdf (and pandas), and .mf4
files still write and read, through python-can and the bench's own reader. Each case runs in a
fresh interpreter, since the deferral acts on the first import of python-can."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

pytest.importorskip("asammdf", reason="the dev extra installs asammdf; this checks its deferral")


def _python(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        capture_output=True, text=True, timeout=120, cwd=str(ROOT), check=False,
    )  # fmt: skip


def _imported(args: list[str]) -> set[str]:
    """The modules a `python -X importtime ARGS` process imported."""
    result = subprocess.run(
        [sys.executable, "-X", "importtime", *args],
        capture_output=True, text=True, timeout=120, cwd=str(ROOT), check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    return {
        line.rsplit("|", 1)[1].strip()
        for line in result.stderr.splitlines()
        if line.startswith("import time:") and "|" in line
    }


@pytest.mark.parametrize(
    "args",
    [
        ["-m", "bench", "get", "--help"],
        ["-m", "rt_plant", "--help"],
        ["-m", "controller", "--help"],
        ["-m", "ecu_sim", "--help"],
    ],
    ids=["bench", "rt_plant", "controller", "ecu_sim"],
)
def test_entry_points_start_without_asammdf(args: list[str]) -> None:
    modules = _imported(args)
    assert "can" in modules and "can.io.mf4" in modules  # python-can itself is imported
    # (importtime lists the refused `import asammdf` itself; none of its modules ran)
    assert not {m for m in modules if m.startswith(("asammdf.", "pandas"))}


def test_without_install_python_can_imports_asammdf() -> None:
    """The cost the deferral saves is real: python-can alone imports asammdf."""
    modules = _imported(["-c", "import can"])
    assert {"asammdf.mdf", "pandas"} <= modules


def test_mf4_writes_and_reads_after_the_deferral(tmp_path: Path) -> None:
    path = tmp_path / "run.mf4"
    result = _python(
        """
        import sys
        from bench.runtime import deferred_mf4
        deferred_mf4.install()
        import can
        assert "asammdf" not in sys.modules, "deferred"
        try:
            can.Logger(sys.argv[1])
        except NotImplementedError:
            pass
        else:
            raise AssertionError("python-can's MF4 writer worked before enable()")
        from bench.rig.recorder import RecordSink
        from bench.runtime.logs import read_log
        sink = RecordSink(__import__("pathlib").Path(sys.argv[1]))
        for i in range(5):
            msg = can.Message(arbitration_id=0x100 + i, data=bytes([i] * 8), timestamp=1.0 + i)
            sink.writer.on_message_received(msg)
        sink.writer.stop()
        frames = read_log(sys.argv[1])
        print(len(frames), [hex(f.arbitration_id) for f in frames], frames[4].data.hex())
        """,
        str(path),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.split()[0] == "5", result.stdout
    assert "'0x104']" in result.stdout and "0404040404040404" in result.stdout
    # The file is a real MDF 4 file: asammdf itself opens it.
    from asammdf import MDF

    with MDF(path) as mdf:
        assert mdf.version.startswith("4.")


def test_reading_an_mf4_in_a_deferred_process_needs_no_call_of_enable(tmp_path: Path) -> None:
    """bench.runtime.logs enables it by the file's extension (.mf4, also upper case)."""
    path = tmp_path / "RUN.MF4"
    write = _python(
        """
        import sys, can
        w = can.Logger(sys.argv[1])
        w.on_message_received(can.Message(arbitration_id=0x7E0, data=b"12345678", timestamp=2.0))
        w.stop()
        """,
        str(path),
    )
    assert write.returncode == 0, write.stderr[-2000:]
    read = _python(
        """
        import sys
        from bench.runtime import deferred_mf4
        deferred_mf4.install()
        from bench.runtime.logs import read_log
        print([(hex(f.arbitration_id), bytes(f.data)) for f in read_log(sys.argv[1])])
        """,
        str(path),
    )
    assert read.returncode == 0, read.stderr[-2000:]
    assert read.stdout.strip() == "[('0x7e0', b'12345678')]"


def test_without_asammdf_the_writer_refuses_in_one_line(tmp_path: Path) -> None:
    """Malformed twin: asammdf missing (hidden from the whole process) after the deferral:
    enable() leaves python-can's own branch, and the recorder says so in one line."""
    result = _python(
        """
        import sys
        sys.modules["asammdf"] = None
        from bench.runtime import deferred_mf4
        deferred_mf4.install()
        from pathlib import Path
        from bench.contract.errors import BenchError
        from bench.rig.recorder import RecordSink, check_output_path
        for check in (check_output_path, RecordSink):
            try:
                check(Path(sys.argv[1]))
            except BenchError as exc:
                print(type(exc).__name__, str(exc).splitlines()[0])
        """,
        str(tmp_path / "x.mf4"),
    )
    assert result.returncode == 0, result.stderr[-2000:]
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 2, result.stdout
    assert lines[0].startswith("ConfigError") and "asammdf" in lines[0]
    assert lines[1].startswith("RecordingError") and "asammdf" in lines[1]
