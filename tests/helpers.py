"""Shared test helpers: where the real sample recordings are, and how to build small files."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import pytest

SAMPLES = Path(__file__).resolve().parents[1].parent / "shared" / "samples" / "opensignals"
SESSION = Path(__file__).resolve().parents[1] / "data" / "session"


def sample(name: str) -> Path:
    """Path of a real sample recording; skips the test where ../shared is absent."""
    path = SAMPLES / name
    if not path.is_file():
        pytest.skip(f"sample {name} not available (../shared absent)")
    return path


def opensignals_text(devices: dict, rows: list[list[int]] | str, *, first_line: str = "",
                     trailing_tab: bool = True) -> bytes:
    """An OpenSignals text file from a header dict and integer rows (or raw body text)."""
    head = first_line or "# OpenSignals Text File Format"
    text = f"{head}\n# {json.dumps(devices)}\n# EndOfHeader\n"
    if isinstance(rows, str):
        return (text + rows).encode()
    end = "\t\n" if trailing_tab else "\n"
    return (text + "".join("\t".join(map(str, r)) + end for r in rows)).encode()


def plux_header(name: str = "00:07:80:00:00:01", labels: tuple[str, ...] = ("CH1", "CH2"),
                rate: float = 1000, resolution: int = 16, position: int = 0,
                device: str = "biosignalsplux", sensor: str = "GONIO") -> dict:
    """The header of one biosignalsplux-style device."""
    n = len(labels)
    return {
        "sensor": [sensor] * n, "device name": name, "column": ["nSeq", "DI", *labels],
        "sync interval": 2, "time": "10:2:3.45", "comments": "", "channels": list(range(1, n + 1)),
        "mode": 0, "digital IO": [0, 1], "firmware version": 772, "device": device,
        "position": position, "sampling rate": rate, "label": list(labels),
        "resolution": [resolution] * n, "date": "2026-1-2", "special": [{}] * n,
    }


def opensignals_head(path: Path, rows: int) -> bytes:
    """The header and the first ``rows`` samples of an OpenSignals text recording."""
    lines = path.read_bytes().split(b"\n")
    body = [i for i, ln in enumerate(lines) if not ln.startswith(b"#")]
    return b"\n".join(lines[:body[0] + rows]) + b"\n"


def session_files(folder: Path, *, rows: int = 3000) -> dict[str, Path]:
    """Valid files made by the commands themselves from the bundled session, into ``folder``.

    A calibration (``cal``), the first ``rows`` samples of the heel slide (``rec``), its angles
    (``angles``) and reclined reference (``ref``, with its ``sidecar``); ``folder`` too.
    """
    from gonioflow.cli import main

    def run(argv):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 0, argv

    cal = folder / "cal.json"
    run(["calibrate", str(SESSION / "calibration.txt"), "--protocol",
         str(SESSION / "calibration_protocol.toml"), "-o", str(cal)])
    rec = folder / "heel.txt"
    rec.write_bytes(opensignals_head(SESSION / "06_heel_slide.txt", rows))
    angles = folder / "angles.csv"
    run(["angles", str(rec), "--calibration", str(cal), "-o", str(angles)])
    ref = folder / "ref.csv"
    run(["reference", str(angles), "--posture", "reclined", "-o", str(ref)])
    return {"folder": folder, "cal": cal, "rec": rec, "angles": angles, "ref": ref,
            "sidecar": ref.with_suffix(".json")}


def truth_angles_frame(slug: str, *, seed: int = 2, repetitions: int = 1, rate_hz: float = 50.0):
    """An Angles table from a synth exercise's ground truth, resampled to ``rate_hz``."""
    import numpy as np
    import pandas as pd

    from gonioflow.joints import ANGLE_COLUMNS, JOINTS
    from gonioflow.synth import synth_exercise

    s = synth_exercise(slug, seed=seed, repetitions=repetitions)
    t = np.arange(0, s.truth["time_s"].iloc[-1], 1 / rate_hz)
    return pd.DataFrame({"time_s": t} | {
        ANGLE_COLUMNS[j]: np.interp(t, s.truth["time_s"], s.truth[ANGLE_COLUMNS[j]])
        for j in JOINTS})


def heel_slide_reference_csv(folder: Path) -> Path:
    """``gonioflow reference`` of the synth heel slide, written into ``folder``; its path."""
    from gonioflow.angles_csv import format_angles_csv
    from gonioflow.cli import main

    angles = folder / "heel_slide.csv"
    angles.write_text(format_angles_csv(truth_angles_frame("heel_slide")))
    out = folder / "ref.csv"
    with pytest.raises(SystemExit) as exc:
        main(["reference", str(angles), "--posture", "reclined", "-o", str(out)])
    assert exc.value.code == 0
    return out


def short_reference_csv(folder: Path, *, name: str = "short", seconds: float = 1.5) -> Path:
    """``gonioflow reference`` of a short made-up knee bend (reclined), into ``folder``."""
    import numpy as np
    import pandas as pd

    from gonioflow.angles_csv import format_angles_csv
    from gonioflow.cli import main

    t = np.arange(0.0, seconds + 1e-9, 0.02)
    s = np.sin(np.pi * t / seconds) ** 2
    frame = pd.DataFrame({"time_s": t, "hip_flexion_deg": 40.0 + 8.0 * s,
                          "knee_flexion_deg": 60.0 + 20.0 * s,
                          "ankle_dorsiflexion_deg": -10.0 + 5.0 * s})
    angles = folder / f"{name}_angles.csv"
    angles.write_text(format_angles_csv(frame))
    out = folder / f"{name}_ref.csv"
    with pytest.raises(SystemExit) as exc:
        main(["reference", str(angles), "--posture", "reclined", "-o", str(out)])
    assert exc.value.code == 0
    return out


def demand_pct_of_limit(result, controller, ddq_d):
    """Peak torque the law asked for per joint, % of the motor limits, recomputed from a trace.

    An unsaturated twin of ``controller`` evaluated at every recorded state of ``result`` (a
    single replay's ReplayResult): independent of how the replay recorded its torques.
    """
    import numpy as np

    from gonioflow.sim import ComputedTorqueController

    free = ComputedTorqueController(controller.model, mode=controller.mode, kp=controller.kp,
                                    td_s=controller.td_s, torque_limits_nm=(np.inf,) * 3,
                                    friction_compensation=controller.friction_compensation)
    asked = np.array([free.step(result.q[k], result.dq[k], result.q_ref[k], result.dq_ref[k],
                                ddq_d[k]) for k in range(result.n_ticks)])
    return 100.0 * np.abs(asked).max(axis=0) / controller.torque_limits_nm


def run_cli(argv, capsys):
    """Run the CLI in process; return (exit code, stdout, stderr)."""
    from gonioflow.cli import main

    with pytest.raises(SystemExit) as exc:
        main(argv)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@contextlib.contextmanager
def scripted_plant_server(start, ticks: int, mode: str = "close"):
    """A plant server on 127.0.0.1 that answers ``ticks`` TORQUEs, then fails as ``mode`` says.

    ``start(hello)`` takes the client's HELLO (``protocol.Hello``) and returns
    ``(substeps, q0, dq0, step)``, ``step(torque_frame)`` advancing a real plant one tick and
    returning its ``(q, dq)`` (three values each, as on the wire). After the last answer the
    server reads one more TORQUE, then: ``"close"`` closes the connection, ``"silent"`` says
    nothing until the client hangs up, ``"garbage"`` sends a STATE for the wrong tick (then
    waits for the hang-up). Yields ``(host, port)``; the 30 s socket timeouts only bound a
    broken test.
    """
    import socket
    import threading

    from gonioflow.replay import protocol as proto
    from gonioflow.replay.tcp import read_frame

    lsock = socket.socket()
    lsock.bind(("127.0.0.1", 0))
    lsock.listen(1)
    lsock.settimeout(30)
    done = threading.Event()

    def run():
        conn, _ = lsock.accept()
        with conn:
            conn.settimeout(30)
            substeps, q, dq, step = start(read_frame(conn, expect=proto.HELLO).hello)
            conn.sendall(proto.pack_hello_ok(substeps, q, dq))
            for k in range(1, ticks + 1):
                f = read_frame(conn, expect=proto.TORQUE, tick=k)
                q, dq = step(f)
                conn.sendall(proto.pack_state(k, k * f.dt_s, q, dq))
            read_frame(conn, expect=proto.TORQUE, tick=ticks + 1)
            if mode == "garbage":  # a STATE for the wrong tick
                conn.sendall(proto.pack_state(ticks + 7, 0.0, q, dq))
            if mode in ("silent", "garbage"):  # wait (bounded) for the client to hang up
                with contextlib.suppress(OSError):
                    while conn.recv(64):
                        pass
        done.set()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        yield lsock.getsockname()
    finally:
        th.join(30)
        lsock.close()
    assert done.is_set(), "the scripted server did not finish"
