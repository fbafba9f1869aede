"""bench.rig.live_view: the rows fit 100 columns with every field at its widest, a rate not
yet measured reads "-", and the TTY view redraws over itself (cursor up) instead of clearing."""

from __future__ import annotations

import io

from bench.contract.dbc import load_database
from bench.contract.protocol import NODES, Flag
from bench.rig import live_view
from bench.rig.status_view import BusView

DB = load_database()


def widest_view() -> BusView:
    view = BusView(DB)
    for node in view.nodes.values():
        node.last_seen_s = 1.0
        node.rate_hz = 99999.9
        node.pages[0] = {"NodeState": 5, "Flags": int(Flag.STALE_INPUT), "StepCount": 2**24 - 1}
        node.pages[1] = {name: top for name, top in node.saturates.items()}
    view.frames = 10**12
    view.body_accel.add(-99.999)
    view.wheel_load.add(-99999.9)
    view.spring_travel.add(-0.99999)
    view.current.add(4.095)
    view.damper_state = 2
    return view


def test_every_row_fits_at_its_widest() -> None:
    view = widest_view()
    processes = dict.fromkeys(NODES, "external")
    rows = live_view.rows(view, processes, 86400.0, 2.0)
    assert len(rows) == 2 + len(NODES) + 1
    assert all(len(row) <= live_view.WIDTH for row in rows), max(rows, key=len)
    assert all("stale" in row for row in rows[2:5])
    dead = live_view.node_row("ECU", "killed by SIGKILL", view.nodes["ECU"], 9.0)
    assert dead.startswith("ECU   dead: killed by SIGKILL; last heartbeat 8.0 s ago")
    assert len(live_view.compact_line(view, 86400.0)) <= live_view.WIDTH


def test_a_rate_not_yet_measured_is_a_dash() -> None:
    view = BusView(DB)
    node = view.nodes["PLANT"]
    node.last_seen_s = 0.5
    node.pages[0] = {"NodeState": 1, "Flags": 0, "StepCount": 10}
    row = live_view.node_row("PLANT", "alive", node, 1.0)
    assert " - " in row and "0.0 Hz" not in row
    assert "PLANT RUN - 0ovr" in live_view.compact_line(view, 1.0)


def test_tty_redraws_in_place_and_clears_for_a_message() -> None:
    out = io.StringIO()
    term = live_view.TerminalView(out, tty=True)
    term.show(["a", "b"], "compact")
    term.show(["c", "d"], "compact")
    assert out.getvalue() == "\x1b[2Ka\n\x1b[2Kb\n\x1b[2F\x1b[2Kc\n\x1b[2Kd\n"
    term.clear()
    assert out.getvalue().endswith("\x1b[2F\x1b[J")
    term.clear()  # nothing drawn: nothing to erase
    assert out.getvalue().endswith("\x1b[2F\x1b[J")
    piped = io.StringIO()
    live_view.TerminalView(piped, tty=False).show(["a", "b"], "compact")
    assert piped.getvalue() == "compact\n"
