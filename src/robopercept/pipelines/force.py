"""Force pipeline: FMA readings -> contacts, abort decisions, free/stuck pushes, report.

Sources: simulated Jenga pushes over the virtual BLE sensor (default), a recording, MIT push
files, a live BLE or serial sensor.

Outputs: ``force.csv`` (stamp, count, status, newtons, push), ``events.jsonl``,
``metrics.json``, PNG plots and ``report.html``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.atomic import atomic_open, atomic_write_bytes, json_safe
from robopercept.core.errors import InvalidInputError
from robopercept.core.extras import available
from robopercept.core.status import Status
from robopercept.io.rosbag import is_bag
from robopercept.learn.push_threshold import (
    PushThreshold,
    SlipDetector,
    balanced_accuracy,
    profile_features,
)
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.sensors.fma import FmaTransfer, decode_frames
from robopercept.sensors.force import (
    AbortMonitor,
    Decision,
    baseline,
    contact_onset,
    detect_contacts,
)
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["ForceResult", "run_force"]

#: readings at the start of a push used to tare the sensor (contact-free approach)
TARE_READINGS = 10


@dataclass
class ForceResult:
    """What the force pipeline measured.

    Attributes
    ----------
    mode : str
        ``simulated``, ``recording``, ``bag``, ``mit_push``, ``ble`` or ``serial``.
    stamps, newtons : (N,) float
        s / N of every reading written to ``force.csv``.
    count, status : (N,) int
        Raw FMA counts and status bits (-1 where the source sends newtons).
    push : (N,) object
        Push (or file) name of each reading.
    events : list of dict
        The lines of ``events.jsonl``.
    threshold : float or None
        N, the abort threshold used.
    model : PushThreshold or SlipDetector or None
        The learnt classifier.
    """

    mode: str
    stamps: np.ndarray
    newtons: np.ndarray
    count: np.ndarray
    status: np.ndarray
    push: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    threshold: float | None = None
    model: Any = None


def _decode_push(frames: np.ndarray, tf: FmaTransfer) -> tuple[np.ndarray, np.ndarray, FmaTransfer]:
    r = decode_frames(frames, transfer=tf, on_fault="count")
    tared = tf.tared(r.count[:TARE_READINGS])
    return r.count, tared.newtons(r.count), tared


def _sim_readings(pushes: Sequence[Any], tf: FmaTransfer) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(p.stamps, _decode_push(p.frames, tf)[1]) for p in pushes]


def _monitor(threshold: float, rate: float) -> AbortMonitor:
    return AbortMonitor(threshold, rate=rate, confirm=3, cutoff_hz=min(20.0, 0.4 * rate))


def _run_simulated(
    seed: int, rate: float, n_stream: int, transport: str, progress: Progress | None
) -> tuple[ForceResult, dict[str, float], dict[str, Any], dict[str, bytes]]:
    from robopercept.sim.jenga_push import simulate_jenga_pushes

    tf = FmaTransfer()
    if progress:
        progress("simulating pushes", 0, 2)
    train = simulate_jenga_pushes(rate=rate, seed=seed)
    test = simulate_jenga_pushes(rate=rate, seed=seed + 1_000_003)
    if progress:
        progress("simulating pushes", 2, 2)
    xtr, xte = _sim_readings(train, tf), _sim_readings(test, tf)
    ytr = np.array([p.stuck for p in train])
    yte = np.array([p.stuck for p in test])
    model = PushThreshold().fit(xtr, ytr)
    feats = profile_features(xte)
    roc = model.roc(feats, yte)
    m: dict[str, float] = {
        "pushes_train": len(train),
        "pushes_test": len(test),
        "stuck_test": int(yte.sum()),
        "threshold_n": model.threshold_,
        "balanced_accuracy_logistic": balanced_accuracy(yte, model.predict(feats)),
        "balanced_accuracy_threshold": balanced_accuracy(yte, model.predict_threshold(feats)),
        "roc_auc": roc["auc"],
    }
    # the abort monitor, causal, on every held-out push
    aborted, ratio, lat = np.zeros(len(test), bool), np.full(len(test), np.nan), []
    for k, ((t, f), p) in enumerate(zip(xte, test, strict=True)):
        mon = _monitor(model.threshold_, rate)
        i = mon.run(t, f)
        if i is not None:
            aborted[k] = True
            ratio[k] = float(np.max(p.force[: i + 1])) / model.threshold_
            lat.append(mon.latency)
    m["stuck_stopped_fraction"] = float(aborted[yte].mean()) if yte.any() else float("nan")
    m["free_aborted_fraction"] = float(aborted[~yte].mean()) if (~yte).any() else float("nan")
    m["abort_force_ratio_max"] = (
        float(np.nanmax(ratio[yte])) if aborted[yte].any() else float("nan")
    )
    m["abort_latency_median_s"] = float(np.median(lat)) if lat else float("nan")

    # stream some held-out pushes through the (virtual) sensor, as the robot would receive them
    order = np.argsort(~yte, kind="stable")  # stuck first, then free; interleave below
    stuck_i, free_i = order[: int(yte.sum())], order[int(yte.sum()) :]
    pick: list[int] = []
    for a, b in zip(stuck_i, free_i, strict=False):
        pick += [int(a), int(b)]
    pick = pick[:n_stream]
    trimmed = []
    for k in pick:
        p = test[k]
        end_t = (p.slip_stamp if p.slip_stamp is not None else p.stamps[-1]) + 0.5
        trimmed.append(p.frames[p.stamps <= end_t])
    res, ble = _stream_pushes(
        [test[k] for k in pick], trimmed, model.threshold_, rate, transport, tf, progress
    )
    m.update(ble)
    res.model, res.threshold = model, model.threshold_
    figs = {
        "force_profiles.png": _profiles_figure(res, model.threshold_),
        "roc.png": _roc_figure(roc, "held-out simulated pushes, logistic score"),
        "free_vs_stuck.png": _distribution_figure(feats[:, 0], yte, model.threshold_),
    }
    meta = {"transport": res.mode, "streamed_pushes": [test[k].name for k in pick]}
    return res, m, meta, figs


def _stream_pushes(
    pushes: Sequence[Any],
    frames: Sequence[np.ndarray],
    threshold: float,
    rate: float,
    transport: str,
    tf: FmaTransfer,
    progress: Progress | None,
) -> tuple[ForceResult, dict[str, float]]:
    from robopercept.sensors.stream import BleStream, ReplayStream

    allf = np.concatenate(frames)
    bounds = np.cumsum([0, *[len(f) for f in frames]])
    names = [p.name for p in pushes]
    m: dict[str, float] = {}
    sensor = air = None
    use_ble = transport == "ble" and available("bumble")
    if use_ble:
        from robopercept.sensors.virtual_ble import VirtualBle

        air = VirtualBle()
        sensor = air.sensor(allf, rate=rate)
        stream: Any = BleStream(sensor.address, central=air.central(), idle_timeout=1.0)
        sensor.play()
        mode = "simulated (virtual BLE)"
    else:
        r = decode_frames(allf, on_fault="count")
        stream = ReplayStream.from_arrays(
            np.arange(allf.shape[0]) / rate, count=r.count, status=r.status
        )
        mode = "simulated (replay" + (", bumble missing)" if transport == "ble" else ")")
    rows: list[tuple[float, int, int, float, str]] = []
    events: list[dict[str, Any]] = []
    latency: list[float] = []
    cur, mon, tared, buf = -1, None, tf, []
    state: dict[str, Any] = {}
    try:
        for n, rd in enumerate(stream):
            seq = rd.seq if rd.seq is not None else n
            k = int(np.searchsorted(bounds, seq, side="right") - 1)
            if k != cur:
                if cur >= 0:
                    events.append(_push_end(names[cur], mon, pushes[cur], state))
                cur, mon, buf, state = k, _monitor(threshold, rate), [], {}
                if progress:
                    progress("streaming pushes", k, len(pushes))
            if sensor is not None and np.isfinite(sensor.sent[seq]):
                latency.append(rd.received - sensor.sent[seq])
            # tare on the push's first readings (the finger approaches without contact)
            if len(buf) < TARE_READINGS:
                buf.append(rd.count)
                if len(buf) == TARE_READINGS:
                    tared = tf.tared(np.asarray(buf))
                f = float("nan")
            else:
                f = float(tared.newtons(rd.count)) if rd.status in (0, 2) else float("nan")
            if np.isfinite(f):
                if "contact" not in state and f >= 0.03:
                    state["contact"] = rd.stamp
                    events.append({"push": names[k], "event": "contact", "stamp": rd.stamp})
                before = mon.decision
                if mon.update(rd.stamp, f) is Decision.ABORT and before is Decision.CONTINUE:
                    events.append(
                        {
                            "push": names[k],
                            "event": "abort",
                            "stamp": rd.stamp,
                            "force_n": f,
                            "latency_s": mon.latency,
                        }
                    )
            rows.append((rd.stamp, int(rd.count), int(rd.status), f, names[k]))
        if cur >= 0:
            events.append(_push_end(names[cur], mon, pushes[cur], state))
    finally:
        stream.close()
        if air is not None:
            air.close()
    if progress:
        progress("streaming pushes", len(pushes), len(pushes))
    c = stream.counters()
    m.update(
        {
            "stream_sent": int(allf.shape[0]),
            "stream_received": c["readings"],
            "stream_dropped": c["dropped"],
            "stream_stale": c["stale"],
            "stream_reconnects": c["reconnects"],
        }
    )
    if latency:
        m["stream_latency_median_ms"] = 1000 * float(np.median(latency))
        m["stream_latency_p99_ms"] = 1000 * float(np.percentile(latency, 99))
    ends = [e for e in events if e["event"] == "push_end"]
    ok = [e["decision"] == ("abort" if e["truth"] == "stuck" else "continue") for e in ends]
    m["streamed_decisions_correct"] = float(np.mean(ok)) if ok else float("nan")
    arr = _rows_to_arrays(rows)
    return ForceResult(mode, *arr, events=events), m


def _push_end(name: str, mon: Any, push: Any, state: dict[str, Any]) -> dict[str, Any]:
    return {
        "push": name,
        "event": "push_end",
        "decision": str(mon.decision),
        "truth": "stuck" if push.stuck else "free",
        "contact_stamp": state.get("contact"),
        "static_force_n": push.static_force,
    }


def _rows_to_arrays(
    rows: Sequence[tuple[float, int, int, float, str]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if not rows:
        e = np.zeros(0)
        return e, e, e.astype(int), e.astype(int), np.zeros(0, object)
    t, c, s, f, n = zip(*rows, strict=True)
    return (
        np.asarray(t, float),
        np.asarray(f, float),
        np.asarray(c, int),
        np.asarray(s, int),
        np.asarray(n, object),
    )


def _run_mit(
    paths: Sequence[Path], progress: Progress | None
) -> tuple[ForceResult, dict[str, float], dict[str, Any], dict[str, bytes]]:
    from sklearn.model_selection import KFold

    from robopercept.core.errors import DatasetFormatError
    from robopercept.io.datasets.mit_push import load_mit_pushes, read_mit_push

    unreadable: list[dict[str, Any]] = []

    def read_many(files: Sequence[Path]) -> list[Any]:
        # a bad file among good ones is named and skipped, not the end of the run
        out = []
        for q in files:
            try:
                out.append(read_mit_push(q))
            except DatasetFormatError as e:
                unreadable.append({"file": q.name, "excluded": f"unreadable: {e}"})
        return out

    recs = []
    for i, p in enumerate(paths):
        if Path(p).is_dir():
            files = sorted(Path(p).glob("*.h5"))
            recs += read_many(files) if files else load_mit_pushes(p)  # raises: no .h5 files
        else:
            recs.append(read_mit_push(p))  # the one file the user named must be readable
        if progress:
            progress("reading pushes", i + 1, len(paths))
    single = len(recs) == 1 and Path(paths[0]).is_file()
    if single:  # learn from the other pushes beside it
        sib = [q for q in sorted(Path(paths[0]).parent.glob("*.h5")) if q.name != recs[0].name]
        recs = recs + read_many(sib)
    usable, events = [], []
    for r in recs:
        t, f = r.force_stamps, r.force
        ev: dict[str, Any] = {"file": r.name}
        distinct = int(np.unique(f).size)
        vicon = r.motion_onset()
        tc = contact_onset(t, f) if distinct >= 20 else None
        ev["contact_onset_s"] = tc
        ev["motion_onset_vicon_s"] = vicon
        ev["motion_onset_pred_s"] = None
        if distinct < 20:
            ev["excluded"] = f"force stream is flat ({distinct} distinct values: a dead sensor)"
        elif vicon is None:
            ev["excluded"] = "the object never moves 0.5 mm (Vicon)"
        elif tc is None:
            ev["excluded"] = "no contact found in the force"
        elif not tc < vicon:
            ev["excluded"] = "Vicon motion before force contact"
        else:
            usable.append(len(events))
        events.append(ev)
    if len(usable) < 5:
        raise InvalidInputError(
            f"MIT push mode needs >= 5 usable push files to learn the slip detector, found "
            f"{len(usable)} of {len(recs)} (reasons: {[e.get('excluded') for e in events]})"
        )
    base = {i: baseline(recs[i].force_stamps, recs[i].force).offset for i in usable}
    rec_t = {
        i: (recs[i].force_stamps, recs[i].force, events[i]["contact_onset_s"], base[i])
        for i in usable
    }
    onset = {i: events[i]["motion_onset_vicon_s"] for i in usable}
    bas, lat, samples = [], [], ([], [])
    ua = np.asarray(usable)
    if single:  # the given file is recs[0]; learn from every other usable file
        splits = [(np.flatnonzero(ua != 0), np.flatnonzero(ua == 0))]
    else:
        splits = list(KFold(min(5, len(usable)), shuffle=True, random_state=0).split(ua))
    for tr, te in splits:
        if te.size == 0:
            continue
        det = SlipDetector().fit([rec_t[int(ua[j])] for j in tr], [onset[int(ua[j])] for j in tr])
        for j in te:
            i = int(ua[j])
            t, f, tc, off = rec_t[i]
            pred = det.predict_onset(t, f, tc, off)
            events[i]["motion_onset_pred_s"] = pred
            if pred is not None:
                lat.append(pred - onset[i])
                events[i]["latency_s"] = pred - onset[i]
            sel = (t >= tc) & (t <= onset[i] + det.after)
            y = (t[sel] >= onset[i]).astype(int)
            bas.append(balanced_accuracy(y, det.predict_samples(t, f, tc, off)[sel]))
            samples[0].append(det.model_.decision_function(det._x(t, f, tc, off)[sel]))
            samples[1].append(y)
    fig_onsets = _mit_figure(recs, events, [i for i in usable if i == 0] if single else usable)
    if single:
        events = events[:1]
    if not single:
        events += unreadable
    m: dict[str, float] = {
        "files": len(events),
        "files_unreadable": 0 if single else len(unreadable),
        "files_usable": len(usable) if not single else int(0 in usable),
        "files_dead_force": sum("flat" in str(e.get("excluded", "")) for e in events),
        "contact_to_motion_median_s": float(np.median([onset[i] - rec_t[i][2] for i in usable])),
    }
    if lat:
        la = np.abs(lat)
        m.update(
            {
                "onset_latency_median_s": float(np.median(lat)),
                "onset_abs_error_median_s": float(np.median(la)),
                "onset_abs_error_p90_s": float(np.percentile(la, 90)),
                "sample_balanced_accuracy_median": float(np.nanmedian(bas)),
                "sample_balanced_accuracy_min": float(np.nanmin(bas)),
                "onset_predicted": len(lat),
            }
        )
    rows = []
    for r in recs[: len(events)]:
        rows += [
            (float(a), -1, -1, float(b), r.name)
            for a, b in zip(r.force_stamps, r.force, strict=True)
        ]
    res = ForceResult("mit_push", *_rows_to_arrays(rows), events=events)
    figs: dict[str, bytes] = {"mit_onsets.png": fig_onsets}
    if samples[0] and not single:
        from sklearn.metrics import roc_auc_score, roc_curve

        s, y = np.concatenate(samples[0]), np.concatenate(samples[1])
        fpr, tpr, _ = roc_curve(y, s)
        auc = float(roc_auc_score(y, s))
        m["sample_roc_auc"] = auc
        figs["roc.png"] = _roc_figure(
            {"fpr": fpr, "tpr": tpr, "auc": auc}, "held-out pushes, per sample: still vs sliding"
        )
    return res, m, {"excluded": {e["file"]: e["excluded"] for e in events if "excluded" in e}}, figs


def _run_stream(
    stream: Any, mode: str, threshold: float, rate: float, tare: bool, duration: float | None
) -> tuple[ForceResult, dict[str, float], dict[str, Any], dict[str, bytes]]:
    rows, events = [], []
    mon = _monitor(threshold, rate)
    tf = stream.transfer
    buf: list[int] = []
    contact = False
    t_start = time.perf_counter()
    try:
        for rd in stream:
            f = rd.force
            if rd.count is not None and tare and len(buf) < TARE_READINGS:
                buf.append(rd.count)
                if len(buf) == TARE_READINGS:
                    tf = stream.transfer.tared(np.asarray(buf))
                f = float("nan")
            elif rd.count is not None:
                f = float(tf.newtons(rd.count)) if rd.status in (0, 2) else float("nan")
            if np.isfinite(f):
                if not contact and f >= 0.03:
                    contact = True
                    events.append({"event": "contact", "stamp": rd.stamp})
                before = mon.decision
                if mon.update(rd.stamp, f) is Decision.ABORT and before is Decision.CONTINUE:
                    events.append(
                        {
                            "event": "abort",
                            "stamp": rd.stamp,
                            "force_n": f,
                            "latency_s": mon.latency,
                        }
                    )
            rows.append(
                (
                    rd.stamp,
                    -1 if rd.count is None else rd.count,
                    -1 if rd.status is None else rd.status,
                    f,
                    mode,
                )
            )
            if duration is not None and time.perf_counter() - t_start > duration:
                break
    except KeyboardInterrupt:  # a live session ends with Ctrl-C: keep what was read
        events.append({"event": "interrupted"})
    finally:
        stream.close()
    res = ForceResult(mode, *_rows_to_arrays(rows), events=events, threshold=threshold)
    m: dict[str, float] = {f"stream_{k}": v for k, v in stream.counters().items()}
    ok = np.isfinite(res.newtons)
    m["force_max_n"] = float(np.max(res.newtons[ok])) if ok.any() else float("nan")
    m["aborted"] = int(mon.decision is Decision.ABORT)
    if ok.sum() >= 2:
        ev = detect_contacts(res.stamps[ok], res.newtons[ok], on=0.03)
        m["contacts"] = len(ev)
    res.events.append({"event": "end", "decision": str(mon.decision)})
    return (
        res,
        m,
        {"threshold_source": "given"},
        {"force_profiles.png": _profiles_figure(res, threshold)},
    )


#: Hz of a stream whose rate is neither given nor in its stamps (live sensors, simulated pushes)
DEFAULT_RATE = 100.0

#: which force of a ``WrenchStamped`` is the push force
WRENCH_AXES = ("norm", "x", "y", "z")


def _wrench_stream(
    path: Path, topic: str | None, axis: str, tare: bool, speed: float | None, tf: FmaTransfer
) -> Any:
    """A bag's ``WrenchStamped`` forces as a replayed newton stream."""
    from robopercept.io.rosbag import bag_wrench
    from robopercept.sensors.stream import ReplayStream

    w = bag_wrench(path, topic)
    w = w[np.argsort(w[:, 0], kind="stable")]  # by header stamp, not by recording order
    f = w[:, 1:4]
    bad = ~np.isfinite(f).all(axis=1)
    if tare:
        first = np.flatnonzero(~bad)[:TARE_READINGS]
        if len(first):
            f = f - f[first].mean(axis=0)
    val = np.linalg.norm(f, axis=1) if axis == "norm" else f[:, "xyz".index(axis)]
    val[bad] = np.nan  # a non-finite message is kept as a reading without a force
    return ReplayStream.from_arrays(w[:, 0], force=val, speed=speed, transfer=tf)


def _default_threshold(seed: int, rate: float) -> float:
    from robopercept.sim.jenga_push import simulate_jenga_pushes

    train = simulate_jenga_pushes(rate=rate, seed=seed)
    x = _sim_readings(train, FmaTransfer())
    return PushThreshold().fit(x, [p.stuck for p in train]).threshold_


@staged()
def run_force(
    source: str | Path | Sequence[str | Path] | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    ble: str | None = None,
    serial: str | None = None,
    rate: float | None = None,
    threshold: float | None = None,
    part: str = "FMAMSDXX005WC2C3",
    fields: Sequence[str] = ("stamp_ms", "count"),
    baudrate: int = 115200,
    speed: float | None = None,
    duration: float | None = None,
    n_stream: int = 8,
    transport: str = "ble",
    tare: bool = True,
    topic: str | None = None,
    axis: str = "norm",
) -> PipelineRun[ForceResult]:
    """Run the force pipeline and write ``force.csv``, ``events.jsonl``, plots and a report.

    Parameters
    ----------
    source : path(s) or None
        None: simulated Jenga pushes (train and held-out sets; ``n_stream`` held-out pushes
        streamed through the virtual BLE sensor at ``rate`` Hz). A ``.csv`` recording
        (replayed at ``speed``, None = at once). ``.h5`` MIT push files or folders of them
        (a single file learns from the other files in its folder). A ROS bag's
        ``geometry_msgs/WrenchStamped`` topic (``[ros]`` extra), replayed like a recording.
    ble, serial : str, optional
        Read a live sensor at this BLE address / serial port instead (until ``duration`` s,
        an idle stream or Ctrl-C).
    rate : float, optional
        Hz of the sensor stream (the abort filter's rate). Default: a recording's or bag's
        median stamp step, else ``DEFAULT_RATE``.
    threshold : float, optional
        Abort threshold in N for recordings and live sensors; default: learnt from simulated
        pushes (``seed``).
    part : str
        FMA part number (its transfer function).
    fields, baudrate : serial line format and speed.
    transport : {"ble", "replay"}
        How the simulated default reaches the monitor.
    tare : bool
        Tare counts on each record's first readings (a bag's forces: subtract the mean force
        vector of its first ``TARE_READINGS`` messages).
    topic : str, optional
        The bag's ``WrenchStamped`` topic (needed when it has more than one).
    axis : {"norm", "x", "y", "z"}
        Which force of a wrench is the push force: the vector's length (default) or one
        component in the message's frame.
    """
    out = Path(out)
    if rate is not None and not (np.isfinite(rate) and 1 <= rate <= 10_000):
        raise InvalidInputError(f"rate must be in [1, 10000] Hz, got {rate!r}")
    given_rate, rate_source = rate is not None, "given"
    if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
        raise InvalidInputError(f"threshold must be > 0 N, got {threshold!r}")
    if transport not in ("ble", "replay"):
        raise InvalidInputError(f"transport must be 'ble' or 'replay', got {transport!r}")
    if sum(x is not None for x in (ble, serial)) + (source is not None) > 1:
        raise InvalidInputError("give one of SOURCE, --ble or --serial")
    tf = FmaTransfer.from_part_number(part)
    srcs = (
        []
        if source is None
        else [Path(s) for s in ([source] if isinstance(source, (str, os.PathLike)) else source)]
    )
    for s in srcs:
        if not s.exists():
            raise InvalidInputError(f"force: no such file or folder: {s}")
    if axis not in WRENCH_AXES:
        raise InvalidInputError(f"axis must be one of {', '.join(WRENCH_AXES)}, got {axis!r}")
    bags = [s for s in srcs if is_bag(s)]
    if bags and len(srcs) != 1:
        raise InvalidInputError(f"give one ROS bag at a time, got {len(srcs)} inputs")
    if topic is not None and not bags:
        raise InvalidInputError(f"--topic {topic}: SOURCE must be a ROS bag")
    if (
        ble is not None
        or serial is not None
        or bags
        or any(s.suffix.lower() == ".csv" for s in srcs)
    ):
        if ble is not None or serial is not None:
            rate = rate or DEFAULT_RATE
            # learnt before the sensor is opened: a live stream must not wait for it
            thr = threshold if threshold is not None else _default_threshold(seed, rate)
        if ble is not None:
            from robopercept.sensors.stream import BleStream

            stream: Any = BleStream(ble, transfer=tf)
            mode = "ble"
        elif serial is not None:
            from robopercept.sensors.stream import SerialStream

            stream = SerialStream(serial, baudrate=baudrate, fields=fields, transfer=tf)
            mode = "serial"
        else:
            if bags:
                stream = _wrench_stream(bags[0], topic, axis, tare, speed, tf)
                mode = "bag"
            else:
                if len(srcs) != 1:
                    raise InvalidInputError("give one .csv recording at a time")
                from robopercept.sensors.stream import ReplayStream

                stream = ReplayStream(srcs[0], speed=speed, transfer=tf)
                mode = "recording"
            if rate is None:
                rate, rate_source = stream.stamp_rate() or DEFAULT_RATE, "stamps"
            thr = threshold if threshold is not None else _default_threshold(seed, rate)
        res, metrics, meta_x, figs = _run_stream(stream, mode, thr, rate, tare, duration)
        meta_x["threshold_source"] = (
            "given" if threshold is not None else f"learnt (simulated pushes, seed {seed})"
        )
    elif srcs:
        bad = [s for s in srcs if not (s.is_dir() or s.suffix.lower() == ".h5")]
        if bad:
            raise InvalidInputError(
                f"force: expected .csv, .h5 or a folder of .h5 pushes, got {bad[0]}"
            )
        res, metrics, meta_x, figs = _run_mit(srcs, progress)
    else:
        rate = rate or DEFAULT_RATE
        res, metrics, meta_x, figs = _run_simulated(seed, rate, n_stream, transport, progress)
    meta_x["rate_source"] = (
        rate_source if res.mode in ("bag", "recording") else ("given" if given_rate else "default")
    )
    meta = run_meta(
        "force",
        mode=res.mode,
        inputs=[str(s) for s in srcs] or ble or serial or "simulated Jenga pushes",
        seed=seed,
        rate_hz=rate,
        part=part,
        threshold_n=res.threshold,
        **meta_x,
    )
    files = {"force": _write_force_csv(out / "force.csv", res)}
    with atomic_open(out / "events.jsonl") as fh:
        for e in res.events:
            fh.write(json.dumps(json_safe(e), allow_nan=False) + "\n")
    files["events"] = out / "events.jsonl"
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)
    for name, png in figs.items():
        files[name] = atomic_write_bytes(out / name, png)
    report = _report(res, metrics, meta, figs)
    files["report"] = report.write(out / "report.html")
    status = Status.OK
    if res.mode.startswith("simulated") and metrics.get("stream_dropped", 0):
        status = Status.QUESTIONABLE
    return PipelineRun(out, metrics, files["report"], files, res, report, status, None, meta)


def _write_force_csv(path: Path, res: ForceResult) -> Path:
    with atomic_open(path) as fh:
        fh.write("stamp,count,status,newtons,push\n")
        for t, c, s, f, n in zip(
            res.stamps, res.count, res.status, res.newtons, res.push, strict=True
        ):
            cs = "" if c < 0 else str(int(c))
            ss = "" if s < 0 else str(int(s))
            fs = "" if not np.isfinite(f) else f"{f:.5f}"
            fh.write(f"{t:.6f},{cs},{ss},{fs},{n}\n")
    return path


def _report(
    res: ForceResult, metrics: dict[str, float], meta: dict[str, Any], figs: dict[str, bytes]
) -> Report:
    report = Report(
        "robopercept force", meta={"mode": res.mode, "version": meta["robopercept_version"]}
    )
    s = report.section("Force sensing")
    if res.mode.startswith("simulated"):
        ok = (
            metrics.get("balanced_accuracy_logistic", 0) >= 0.95
            and metrics.get("stream_dropped", 1) == 0
        )
        s.status(
            ok,
            f"Free/stuck balanced accuracy {metrics['balanced_accuracy_logistic']:.3f} on {metrics['pushes_test']} held-out pushes; threshold {metrics['threshold_n']:.3f} N; {metrics['stream_dropped']} notifications lost",
        )
        s.text(
            "Simulated Jenga pushes (quasi-static friction model, FMA frames with noise and a "
            "zero offset): a classifier learnt on one tower set, tested on another; the abort "
            f"monitor ran causally on every held-out push. Transport: {res.mode}."
        )
    elif res.mode == "mit_push":
        s.text(
            "MIT MCube pushes: contact onset from the force, motion onset from Vicon (0.5 mm), "
            "and the motion onset predicted from the force alone by a slip detector learnt on "
            "the other pushes (5-fold, split by push). Excluded files are listed below."
        )
        ex = meta.get("excluded") or {}
        if ex:
            s.table([[k, v] for k, v in ex.items()], ["excluded file", "reason"])
    else:
        s.text(
            f"{res.mode}: {len(res.stamps)} readings; abort threshold {res.threshold:.3f} N ({meta.get('threshold_source')})."
        )
    s.table(metrics)
    for name, png in figs.items():
        s.figure(png, name.removesuffix(".png").replace("_", " "))
    return report


def _profiles_figure(res: ForceResult, threshold: float) -> bytes:
    fig, ax = new_figure(size=(7.5, 4.0))
    names = list(dict.fromkeys(res.push.tolist()))[:6]
    for n in names:
        sel = res.push == n
        t = res.stamps[sel]
        if t.size == 0:
            continue
        (line,) = ax.plot(t - t[0], res.newtons[sel], lw=1, label=str(n))
        for e in res.events:
            mine = e.get("push", res.mode) == n or ("push" not in e and len(names) == 1)
            if mine and e["event"] in ("contact", "abort") and e.get("stamp") is not None:
                ax.axvline(
                    e["stamp"] - t[0],
                    color=line.get_color(),
                    ls=":" if e["event"] == "contact" else "--",
                    lw=0.8,
                )
    ax.axhline(threshold, color="k", lw=0.8, label=f"threshold {threshold:.2f} N")
    ax.set_xlabel("time in push [s]")
    ax.set_ylabel("force [N]")
    ax.set_title("force (dotted: contact, dashed: abort)")
    ax.legend(fontsize=7)
    return save_figure(fig)


def _roc_figure(roc: dict[str, Any], title: str) -> bytes:
    fig, ax = new_figure(size=(4.5, 4.0))
    ax.plot(roc["fpr"], roc["tpr"], lw=1.5, label=f"AUC {roc['auc']:.3f}")
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_title(title, fontsize=8)
    ax.legend()
    return save_figure(fig)


def _distribution_figure(peak: np.ndarray, stuck: np.ndarray, threshold: float) -> bytes:
    fig, ax = new_figure(size=(6.0, 3.5))
    bins = np.linspace(0, max(float(peak.max()), threshold * 2), 40)
    ax.hist(peak[~stuck], bins=bins, alpha=0.6, label="free")
    ax.hist(peak[stuck], bins=bins, alpha=0.6, label="stuck")
    ax.axvline(threshold, color="k", lw=1, label=f"learnt threshold {threshold:.3f} N")
    ax.set_xlabel("peak force before slip [N]")
    ax.set_ylabel("pushes")
    ax.legend()
    return save_figure(fig)


def _mit_figure(
    recs: Sequence[Any], events: Sequence[dict[str, Any]], usable: Sequence[int]
) -> bytes:
    fig, ax = new_figure(size=(7.5, 4.0))
    for i in list(usable)[:5]:
        r, e = recs[i], events[i]
        t0 = e["contact_onset_s"]
        (line,) = ax.plot(
            r.force_stamps - t0, r.force, lw=1, label=r.shape + f" {r.speed * 1000:.0f} mm/s"
        )
        ax.axvline(e["motion_onset_vicon_s"] - t0, color=line.get_color(), ls=":", lw=0.8)
        if e["motion_onset_pred_s"] is not None:
            ax.axvline(e["motion_onset_pred_s"] - t0, color=line.get_color(), ls="--", lw=0.8)
    ax.set_xlim(-0.1, 0.5)
    ax.set_xlabel("time from force contact [s]")
    ax.set_ylabel("|f| [N]")
    ax.set_title("dotted: Vicon motion onset, dashed: predicted from force")
    ax.legend(fontsize=7)
    return save_figure(fig)
