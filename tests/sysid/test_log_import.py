"""PX4 ULog and ROS 2 bag logs as the SysID log format: the tests write small logs of each kind from
a synthetic log with known parameters, read them back, and fit from them as from the CSV."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from jugglerl.cli import main
from jugglerl.sysid.log_format import BALL_POS, QUAD_POS, QUAD_QUAT, THROTTLE, read_log
from jugglerl.sysid.log_import import interpolate_quat, merge_streams, ned_frd_to_enu_flu, read_any_log
from jugglerl.sysid.synth import SynthConfig, synth_log
from jugglerl.task.config import TaskConfig

SIM = TaskConfig.preset("twin").sim


def _same_rotation(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """Unit quaternions equal up to sign, row by row."""
    return bool(np.all(np.minimum(np.abs(a - b).max(1), np.abs(a + b).max(1)) < tol))


def test_px4_frames_to_enu_flu():
    # PX4 identity attitude: nose north, belly down; in ENU/FLU that is a yaw of +90 deg about z up
    pos, quat = ned_frd_to_enu_flu(np.array([[1.0, 2.0, -3.0]]), np.array([[1.0, 0.0, 0.0, 0.0]]))
    assert np.allclose(pos, [[2.0, 1.0, 3.0]])
    assert _same_rotation(quat, np.array([[np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]]), 1e-12)
    # nose east in NED (yaw +90 deg about z down) is no rotation at all in ENU/FLU
    _, quat = ned_frd_to_enu_flu(np.zeros((1, 3)), np.array([[np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]]))
    assert _same_rotation(quat, np.array([[1.0, 0.0, 0.0, 0.0]]), 1e-12)


def test_quaternion_interpolation_and_stream_merge():
    q = np.array([[1.0, 0.0, 0.0, 0.0], [-np.cos(0.2), 0.0, 0.0, -np.sin(0.2)]])  # same hemisphere after sign
    mid = interpolate_quat(np.array([-1.0, 0.5, 2.0]), np.array([0.0, 1.0]), q)
    assert np.isnan(mid[0]).all() and np.isnan(mid[2]).all()
    assert _same_rotation(mid[1:2], np.array([[np.cos(0.1), 0.0, 0.0, np.sin(0.1)]]), 1e-3)
    log = merge_streams([(np.array([1.0, 2.0]), {"a": np.array([1.0, 2.0])}),
                         (np.array([2.0, 3.0]), {"b": np.array([5.0, 6.0])})], "<test>")
    assert log.t.tolist() == [0.0, 1.0, 2.0]
    assert np.isnan(log.columns["a"][2]) and log.columns["b"][1] == 5.0 and np.isnan(log.columns["b"][0])


# -- PX4 ULog: a minimal file in the format PX4 writes (header, flag bits, formats, subscriptions, data)

def _ulog_message(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def write_ulog(path, topics: dict[str, tuple[list[str], np.ndarray]]) -> None:
    """topics: name -> (["float x", "float[4] q", ...] after 'uint64_t timestamp', rows (T, 1 + fields)),
    the first column the timestamp in microseconds."""
    out = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0))
    out += _ulog_message("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for name, (fields, _) in topics.items():
        out += _ulog_message("F", f"{name}:uint64_t timestamp;{''.join(f + ';' for f in fields)}".encode())
    for msg_id, name in enumerate(topics):
        out += _ulog_message("A", struct.pack("<BH", 0, msg_id) + name.encode())
    rows = []
    for msg_id, (_, data) in enumerate(topics.values()):
        for row in data:
            payload = struct.pack("<HQ", msg_id, int(row[0])) + struct.pack(f"<{len(row) - 1}f", *row[1:])
            rows.append((int(row[0]), _ulog_message("D", payload)))
    for _, message in sorted(rows, key=lambda r: r[0]):
        out += message
    path.write_bytes(bytes(out))


def _enu_flu_to_ned_frd(pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # the inverse map is the same map (both frame changes are involutions)
    return ned_frd_to_enu_flu(pos, quat)


def test_ulog_hover_log_reads_back_and_fits_like_the_csv(tmp_path, capsys):
    pytest.importorskip("pyulog")
    log = synth_log(SIM, SynthConfig(kind="hover", segments=2, seed=0, rate_hz=100.0))
    csv_path = tmp_path / "hover.csv"
    from jugglerl.sysid.log_format import write_log

    write_log(csv_path, log)
    ref = read_log(csv_path)
    pose = ref.valid(*QUAD_POS, *QUAD_QUAT)
    thr = np.isfinite(ref.columns[THROTTLE])
    t_us = np.round(1e6 * (ref.t + 10.0))  # PX4 time is microseconds since boot
    ned, q_frd = _enu_flu_to_ned_frd(ref.get(*QUAD_POS)[pose], ref.get(*QUAD_QUAT)[pose])
    path = tmp_path / "flight.ulg"
    write_ulog(path, {
        "vehicle_local_position": (["float x", "float y", "float z"], np.column_stack([t_us[pose], ned])),
        "vehicle_attitude": (["float[4] q"], np.column_stack([t_us[pose], q_frd])),
        "vehicle_thrust_setpoint": (["float[3] xyz"], np.column_stack(
            [t_us[thr], np.zeros(thr.sum()), np.zeros(thr.sum()), -ref.columns[THROTTLE][thr]])),
    })
    got = read_any_log(path)
    assert "vehicle_thrust_setpoint.xyz[2]" in " ".join(got.comments)
    gp = got.valid(*QUAD_POS, *QUAD_QUAT)
    assert gp.sum() == pose.sum()
    assert np.allclose(got.get(*QUAD_POS)[gp], ref.get(*QUAD_POS)[pose], atol=1e-5)
    assert _same_rotation(got.get(*QUAD_QUAT)[gp], ref.get(*QUAD_QUAT)[pose], 1e-5)
    gt = np.isfinite(got.columns[THROTTLE])
    assert np.allclose(got.columns[THROTTLE][gt], ref.columns[THROTTLE][thr], atol=1e-6)
    assert np.allclose(got.t[gp], ref.t[pose] - ref.t[min(np.flatnonzero(pose)[0], np.flatnonzero(thr)[0])],
                       atol=2e-6)

    fits = []
    for source in (csv_path, path):
        assert main(["sysid", "thrust", "--log", str(source), "--json", "-"]) == 0
        import json

        fits.append(json.loads(capsys.readouterr().out)["k_f"])
    assert fits[1] == pytest.approx(fits[0], rel=1e-4)
    assert fits[1] == pytest.approx(SIM.quad.k_f, rel=0.02)

    csv_out = tmp_path / "converted.csv"
    assert main(["sysid", "convert", "--log", str(path), "--out", str(csv_out)]) == 0
    assert np.allclose(read_log(csv_out).columns["quad_z"][gp], ref.columns["quad_z"][pose], atol=1e-5)


def test_ulog_errors_are_clear(tmp_path):
    pytest.importorskip("pyulog")
    path = tmp_path / "nopose.ulg"
    write_ulog(path, {"vehicle_attitude": (["float[4] q"], np.array([[0, 1, 0, 0, 0], [1000, 1, 0, 0, 0]]))})
    with pytest.raises(ValueError, match="vehicle_local_position"):
        read_any_log(path)
    bad = tmp_path / "junk.ulg"
    bad.write_bytes(b"not a ulog at all")
    with pytest.raises(ValueError, match="not a readable ULog"):
        read_any_log(bad)


# -- ROS 2 bags, written with rosbags -------------------------------------------------------------

def _write_bag(path, log, quad_topic="/vicon/quad", ball_topic="/vicon/ball") -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    PoseStamped, PointStamped = T["geometry_msgs/msg/PoseStamped"], T["geometry_msgs/msg/PointStamped"]

    def header(t: float):
        sec = int(t)
        return Header(stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id="world")

    with Writer(path, version=8) as w:
        cq = w.add_connection(quad_topic, PoseStamped.__msgtype__, typestore=ts)
        cb = w.add_connection(ball_topic, PointStamped.__msgtype__, typestore=ts)
        quad_ok, ball_ok = log.valid(*QUAD_POS, *QUAD_QUAT), log.valid(*BALL_POS)
        for i, t in enumerate(log.t + 1000.0):
            ns = int(round(t * 1e9)) + 3_000_000  # received 3 ms after the stamp
            if quad_ok[i]:
                p, q = log.get(*QUAD_POS)[i], log.get(*QUAD_QUAT)[i]
                msg = PoseStamped(header=header(t), pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]),
                                                               orientation=Quat(x=q[1], y=q[2], z=q[3], w=q[0])))
                w.write(cq, ns, ts.serialize_cdr(msg, PoseStamped.__msgtype__))
            if ball_ok[i]:
                b = log.get(*BALL_POS)[i]
                msg = PointStamped(header=header(t), point=Point(x=b[0], y=b[1], z=b[2]))
                w.write(cb, ns, ts.serialize_cdr(msg, PointStamped.__msgtype__))


def test_ros2_bag_drop_tests_read_back_and_fit_like_the_csv(tmp_path, capsys):
    pytest.importorskip("rosbags")
    import json

    from jugglerl.sysid.log_format import write_log

    log = synth_log(SIM, SynthConfig(kind="drop", segments=40, seed=2))
    csv_path = tmp_path / "drops.csv"
    write_log(csv_path, log)
    ref = read_log(csv_path)
    bag = tmp_path / "drops_bag"
    _write_bag(bag, ref)
    got = read_any_log(bag, {"quad": "/vicon/quad", "ball": "/vicon/ball"})
    sampled = ref.valid(*QUAD_POS, *QUAD_QUAT) | ref.valid(*BALL_POS)  # rows where both dropped out: no message
    assert len(got) == sampled.sum()
    t_ref = ref.t[sampled]
    assert np.allclose(got.t, t_ref - t_ref[0], atol=1e-6)  # header stamps, not receive times
    for cols in (QUAD_POS, QUAD_QUAT, BALL_POS):
        a, b = got.get(*cols), ref.get(*cols)[sampled]
        assert np.array_equal(np.isnan(a), np.isnan(b)) and np.allclose(a[~np.isnan(a)], b[~np.isnan(b)])

    fits = []
    for source in (csv_path, bag):
        assert main(["sysid", "restitution", "--log", str(source), "--quad-topic", "/vicon/quad",
                     "--ball-topic", "/vicon/ball", "--min-bounces", "20", "--json", "-"]) == 0
        fits.append(json.loads(capsys.readouterr().out))
    for key in ("sweet_radius", "e_sweet", "e_outer"):
        assert fits[1][key] == pytest.approx(fits[0][key], rel=1e-6)
    assert fits[1]["e_sweet"] == pytest.approx(SIM.racket.e_sweet, abs=0.03)


def test_ros2_bag_without_the_topics_names_what_it_has(tmp_path, capsys):
    pytest.importorskip("rosbags")
    log = synth_log(SIM, SynthConfig(kind="throw", segments=1, seed=0))
    bag = tmp_path / "bag"
    _write_bag(bag, log)
    assert main(["sysid", "drag", "--log", str(bag)]) == 2  # the default topics are /quad/pose, /ball/pose
    err = capsys.readouterr().err.strip()
    assert "/vicon/ball" in err and "--ball-topic" in err and "\n" not in err
