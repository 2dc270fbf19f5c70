"""The force pipeline on its three kinds of input, and the CLI as a user runs it."""

from __future__ import annotations

import importlib.util
import json
import os
import threading
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.cli.main import main
from robopercept.errors import InvalidInputError
from robopercept.pipelines.force import run_force


def _events(p: Path) -> list[dict]:
    return [json.loads(line) for line in (p / "events.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("force") / "sim"
    return run_force(out=out, seed=3, transport="replay", n_stream=10)


def test_simulated_pushes(sim_run) -> None:
    m = sim_run.metrics
    assert m["balanced_accuracy_logistic"] >= 0.95 and m["balanced_accuracy_threshold"] >= 0.95
    assert m["free_aborted_fraction"] < 0.05 and m["stuck_stopped_fraction"] >= 0.95
    assert m["abort_force_ratio_max"] < 1.5
    assert m["stream_received"] == m["stream_sent"] and m["streamed_decisions_correct"] >= 0.9
    ends = [e for e in _events(sim_run.out) if e["event"] == "push_end"]
    assert len(ends) == 10 and {e["truth"] for e in ends} == {"free", "stuck"}
    for f in ("force.csv", "roc.png", "free_vs_stuck.png", "force_profiles.png", "report.html"):
        assert (sim_run.out / f).stat().st_size > 0


def test_recording_replay_and_cli(sim_run, tmp_path) -> None:
    rec = sim_run.out / "force.csv"
    out = tmp_path / "rec"
    assert main(["force", str(rec), "--out", str(out), "--threshold", "0.3", "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["stream_readings"] == sim_run.metrics["stream_received"]
    assert m["aborted"] == 1 and m["meta"]["threshold_source"] == "given"
    ev = _events(out)
    assert ev[0]["event"] == "contact" and any(e["event"] == "abort" for e in ev)
    # input untouched, output refused inside it
    assert rec.read_bytes() == (sim_run.out / "force.csv").read_bytes()
    assert main(["force", str(rec), "--out", str(sim_run.out), "--quiet"]) == 2


def test_mit_push_folder(tmp_path) -> None:
    d = need_dataset("mit_push") / "abs_train"
    run = run_force(d, out=tmp_path / "mit")
    m = run.metrics
    assert m["files"] == 50 and m["files_dead_force"] == 13 and m["files_usable"] == 35
    # measured on held-out pushes (5-fold, split by push): 21 ms late median, p90 30 ms
    assert abs(m["onset_latency_median_s"]) <= 0.03
    assert m["onset_abs_error_p90_s"] <= 0.05
    assert m["sample_balanced_accuracy_median"] >= 0.93 and m["sample_roc_auc"] >= 0.95
    ev = _events(run.out)
    assert len(ev) == 50
    good = [e for e in ev if "excluded" not in e]
    assert all(
        e["contact_onset_s"] < e["motion_onset_vicon_s"] and e["motion_onset_pred_s"] > 1.4e9
        for e in good
    )
    # the prediction uses the force alone: measured worst case 0.22 s (one hex push)
    assert max(abs(e["latency_s"]) for e in good) < 0.3


def test_single_mit_file_learns_from_its_folder(tmp_path) -> None:
    d = need_dataset("mit_push") / "abs_train"
    f = sorted(d.glob("*hex*.h5"))[0]
    out = tmp_path / "one"
    assert main(["force", str(f), "--out", str(out), "--quiet"]) == 0
    (e,) = _events(out)
    assert e["file"] == f.name and abs(e["latency_s"]) < 0.1


def test_serial_cli_on_a_pty(tmp_path) -> None:
    pytest.importorskip("serial")
    master, slave = os.openpty()
    port = os.ttyname(slave)
    from robopercept.sensors.fma import FmaTransfer

    tf = FmaTransfer()
    zero = 2500
    force = np.r_[np.zeros(30), np.linspace(0, 1.0, 70)]
    counts = np.rint(force / tf.newtons_per_count + zero).astype(int)

    def arduino() -> None:
        import time

        time.sleep(0.5)
        for i, c in enumerate(counts):
            os.write(master, f"{i * 10},{c}\n".encode())

    th = threading.Thread(target=arduino)
    th.start()
    out = tmp_path / "live"
    rc = main(["force", "--serial", port, "--threshold", "0.5", "--out", str(out), "--quiet"])
    th.join()
    os.close(master)
    os.close(slave)
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["stream_readings"] == 100 and m["aborted"] == 1
    ab = next(e for e in _events(out) if e["event"] == "abort")
    assert 0.5 <= ab["force_n"] < 0.6  # tared on the first readings (zero 2500, not 3277)


def test_bad_inputs(tmp_path, capsys) -> None:
    assert main(["force", "--serial", "/dev/robopercept-none", "--out", str(tmp_path / "a")]) == 2
    assert "cannot open serial port" in capsys.readouterr().err
    if importlib.util.find_spec("bleak") is not None:
        # no BLE stack (CI) or no such device: one clear line, exit 2
        assert main(["force", "--ble", "AA:BB:CC:DD:EE:FF", "--out", str(tmp_path / "e")]) == 2
        err = capsys.readouterr().err
        assert "cannot connect to BLE device" in err or "did not answer" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("stamp,count\n0.0,12\n0.01,x\n")
    assert main(["force", str(bad), "--out", str(tmp_path / "b"), "--threshold", "1"]) == 2
    assert f"{bad}:3" in capsys.readouterr().err
    with pytest.raises(InvalidInputError, match="rate"):
        run_force(out=tmp_path / "c", rate=0.0)
    with pytest.raises(InvalidInputError, match="one of"):
        run_force(bad, out=tmp_path / "d", serial="loop://")


def test_mit_folder_with_a_bad_file_among_good_ones(tmp_path) -> None:
    import shutil

    d = need_dataset("mit_push") / "abs_train"
    folder = tmp_path / "pushes"
    folder.mkdir()
    for f in sorted(d.glob("*hex*.h5"))[:8]:
        shutil.copy(f, folder / f.name)
    (folder / "broken.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 50)  # a cut-off file
    out = tmp_path / "out"
    assert main(["force", str(folder), "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["files_unreadable"] == 1 and m["files"] == 9 and m["files_usable"] >= 5
    bad = [e for e in _events(out) if e["file"] == "broken.h5"]
    assert len(bad) == 1 and bad[0]["excluded"].startswith("unreadable")
    assert "broken.h5" in (out / "report.html").read_text()
    assert main(["force", str(folder / "broken.h5"), "--out", str(tmp_path / "o2")]) == 2


def _assert_same_events(a: Path, b: Path) -> None:
    """The same events in both runs, their numbers equal to 1e-6 (stamps via integer ns)."""
    ea, eb = _events(a), _events(b)
    assert [e["event"] for e in ea] == [e["event"] for e in eb]
    for e, r in zip(ea, eb, strict=True):
        assert e.keys() == r.keys()
        for k in e:
            assert e[k] == pytest.approx(r[k], abs=1e-6), k


def _wrench_rows(stamps: np.ndarray, fx: np.ndarray, fy: np.ndarray, fz: np.ndarray) -> np.ndarray:
    z = np.zeros_like(stamps)
    return np.column_stack([stamps, fx, fy, fz, z, z, z])


@pytest.fixture(scope="module")
def real_push():
    """A real MIT push (force at the pusher, 250 Hz) as stamps and in-plane force components."""
    pytest.importorskip("h5py")
    from robopercept.io.datasets.mit_push import read_mit_push

    d = need_dataset("mit_push") / "abs_train"
    rec = read_mit_push(sorted(d.glob("*hex*.h5"))[0])  # (rect1 files have a dead stream)
    w = rec.ft_wrench
    f = np.hypot(w[:, 1], w[:, 2])
    assert f.max() > 1.0 and len(np.unique(f)) > 100  # a live stream that loads the sensor
    return w[:, 0], w[:, 1], w[:, 2]


def test_bag_wrench_replays_like_the_recording(real_push, tmp_path) -> None:
    pytest.importorskip("rosbags")
    from robopercept.io.rosbag import BagStreams, bag_wrench, write_bag

    t, fx, fy = real_push
    n = np.hypot(fx, fy)
    csv = tmp_path / "push.csv"
    csv.write_text(
        "stamp,newtons\n"
        + "".join(f"{a!r},{b!r}\n" for a, b in zip(t.tolist(), n.tolist(), strict=True))
    )
    rows = _wrench_rows(t, fx, fy, np.zeros_like(t))
    bag = write_bag(tmp_path / "push_bag", BagStreams(wrench=rows))
    back = bag_wrench(bag)  # stamps as integer ns: Unix seconds to 1e-6 s
    np.testing.assert_allclose(back[:, 0], t, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(back[:, 1:], rows[:, 1:])
    thr = 0.5 * float(n.max())
    ref = run_force(csv, out=tmp_path / "csv", threshold=thr)
    run = run_force(bag, out=tmp_path / "bag", threshold=thr, tare=False)
    assert run.result.mode == "bag"
    # the abort filter runs at the stream's own rate (this push: 250 Hz), not a default
    assert run.meta["rate_source"] == ref.meta["rate_source"] == "stamps"
    assert run.meta["rate_hz"] == pytest.approx(250.0, rel=0.01)
    np.testing.assert_allclose(run.result.stamps, ref.result.stamps, rtol=0, atol=1e-6)
    np.testing.assert_allclose(run.result.newtons, ref.result.newtons, rtol=0, atol=1e-12)
    strip = ("stream_", "meta")
    assert {k: v for k, v in run.metrics.items() if not k.startswith(strip)} == {
        k: v for k, v in ref.metrics.items() if not k.startswith(strip)
    }
    assert run.metrics["aborted"] == 1
    _assert_same_events(run.out, ref.out)
    assert [e["event"] for e in _events(run.out)] == ["contact", "abort", "end"]
    # a sensor offset on every axis is tared away: the same decisions at the same stamps
    off = _wrench_rows(t, fx + 0.4, fy - 0.25, np.full_like(t, 0.3))
    tared = run_force(
        write_bag(tmp_path / "offset_bag", BagStreams(wrench=off)),
        out=tmp_path / "o",
        threshold=thr,
    )
    plain = run_force(bag, out=tmp_path / "p", threshold=thr)
    np.testing.assert_allclose(tared.result.newtons, plain.result.newtons, atol=1e-9)
    _assert_same_events(tared.out, plain.out)
    untared = run_force(
        tmp_path / "offset_bag", out=tmp_path / "u", threshold=thr, tare=False, axis="z"
    )
    assert np.allclose(untared.result.newtons, 0.3)  # one component, as recorded


def test_bag_cli_and_bad_bags(tmp_path, capsys) -> None:
    pytest.importorskip("rosbags")
    from robopercept.io.rosbag import BagStreams, write_bag

    t = np.arange(300) / 100.0
    f = np.clip((t - 1.0) * 2.0, 0.0, None)  # contact at 1 s, 2 N/s: over 1 N after 1.5 s
    two = BagStreams(wrench=_wrench_rows(t, np.zeros_like(t), np.zeros_like(t), f))
    bag = write_bag(tmp_path / "b", two)
    out = tmp_path / "o"
    assert main(["force", str(bag), "--threshold", "1", "--axis", "z", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["meta"]["mode"] == "bag" and m["aborted"] == 1 and m["stream_readings"] == 300
    abort = next(e for e in _events(out) if e["event"] == "abort")
    assert 1.5 <= abort["stamp"] <= 1.6  # 3 readings over 1 N, behind a 20 Hz filter
    # a bag without a wrench topic, or an image bag named with --topic: the topics are listed
    img = write_bag(tmp_path / "img", BagStreams(images=[(0.0, np.zeros((8, 8), np.uint8))]))
    assert main(["force", str(img), "--threshold", "1", "--out", str(tmp_path / "x")]) == 2
    assert "0 WrenchStamped topics" in capsys.readouterr().err
    assert (
        main(["force", str(img), "--topic", "/camera/image_raw", "--out", str(tmp_path / "y")]) == 2
    )
    assert "sensor_msgs/msg/Image" in capsys.readouterr().err
    assert main(["force", str(bag), str(img), "--out", str(tmp_path / "z")]) == 2
    assert "one ROS bag" in capsys.readouterr().err
    with pytest.raises(InvalidInputError, match="axis"):
        run_force(bag, out=tmp_path / "w", axis="torque")
    with pytest.raises(InvalidInputError, match="--topic"):
        run_force(out=tmp_path / "v", topic="/wrench")
