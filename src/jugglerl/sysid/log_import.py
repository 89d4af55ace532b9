"""Logs labs already have, as the SysID log format: PX4 ULog files and ROS 2 bags.

Both are read with their well-kept libraries (``pyulog``, ``rosbags``: optional, the ``ulog`` and
``rosbag`` extras) and mapped onto the columns of :mod:`jugglerl.sysid.log_format`, so every sysid
tool takes them through ``--log`` and ``jugglerl sysid convert`` writes them as CSV.

**PX4 ULog** (``.ulg``): the drone only (PX4 does not log the ball), enough for ``sysid thrust``.

================================  =========================================================================
column                            ULog source
================================  =========================================================================
``quad_x, quad_y, quad_z``        ``vehicle_local_position`` x, y, z (NED) -> world ENU (x_e = y_n, ...)
``quad_qw .. quad_qz``            ``vehicle_attitude`` q (FRD body -> NED), interpolated to the position
                                  times, -> FLU body -> ENU
``throttle``                      ``vehicle_thrust_setpoint`` -xyz[2] (PX4 >= 1.14), else
                                  ``vehicle_rates_setpoint`` -thrust_body[2], else ``actuator_controls_0``
                                  control[3]; PX4's normalised collective thrust, taken as the fraction of
                                  4 f_max (true for a linear thrust model, ``THR_MDL_FAC`` = 0)
================================  =========================================================================

**ROS 2 bag** (a bag folder, or its ``.db3`` / ``.mcap`` file): frames as in ROS (REP 103: world ENU,
body FLU), which is the log format's convention. Topics are named by the caller (defaults
:data:`DEFAULT_TOPICS`): ``quad`` a ``geometry_msgs/PoseStamped``, ``PoseWithCovarianceStamped``,
``TransformStamped`` or ``nav_msgs/Odometry``; ``ball`` one of those or a ``PointStamped``;
``throttle`` a ``std_msgs/Float32``/``Float64`` (optional). Sample times are the header stamps
(the bag's receive time for messages without a header).

Time starts at 0 at the first sample; streams keep their own rows (cells of other streams empty),
rows at the same time are merged.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from jugglerl.sysid.log_format import BALL_POS, QUAD_POS, QUAD_QUAT, THROTTLE, Log, make_log

DEFAULT_TOPICS = {"quad": "/quad/pose", "ball": "/ball/pose", "throttle": "/throttle"}
"""Role -> ROS 2 topic read by :func:`read_rosbag` unless the caller names others."""

_TOPIC = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
MAX_TOPIC_CHARS = 255
"""Longest topic name accepted."""


def valid_topic(name: str) -> bool:
    """``name`` is a fully expanded ROS 2 topic name: tokens of letters, digits and underscores that do not
    start with a digit, separated by single slashes, no trailing slash, at most :data:`MAX_TOPIC_CHARS`."""
    return len(name) <= MAX_TOPIC_CHARS and _TOPIC.fullmatch(name) is not None


ULOG_TOPICS = ("vehicle_local_position", "vehicle_attitude", "vehicle_thrust_setpoint", "vehicle_rates_setpoint",
               "actuator_controls_0")
"""ULog topics :func:`read_ulog` reads."""

_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def _need(module: str, extra: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ValueError(f"reading this log needs the {module.split('.')[0]} package: pip install "
                         f"{'pyulog' if extra == 'ulog' else 'rosbags'} (or jugglerl[{extra}])") from None


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions (w, x, y, z) -> (T, 3, 3)."""
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def _matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations -> (T, 4) unit quaternions (w, x, y, z), w >= 0 (Shepperd's method)."""
    out = np.empty((len(m), 4))
    for i, r in enumerate(m):
        tr = np.trace(r)
        k = int(np.argmax([tr, r[0, 0], r[1, 1], r[2, 2]]))
        if k == 0:
            s = 2.0 * np.sqrt(1.0 + tr)
            q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        else:
            a, b, c = ((0, 1, 2), (1, 2, 0), (2, 0, 1))[k - 1]
            s = 2.0 * np.sqrt(1.0 + r[a, a] - r[b, b] - r[c, c])
            q = np.empty(4)
            q[0] = (r[c, b] - r[b, c]) / s
            q[1 + a] = 0.25 * s
            q[1 + b] = (r[a, b] + r[b, a]) / s
            q[1 + c] = (r[a, c] + r[c, a]) / s
        q = np.asarray(q)
        out[i] = q if q[0] >= 0 else -q
    return out


def ned_frd_to_enu_flu(pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PX4 frames -> the log's: pos (T, 3) NED -> ENU; quat (T, 4) FRD body -> NED as FLU body -> ENU."""
    rot = _NED_TO_ENU @ _quat_to_matrix(quat) @ _FLU_TO_FRD
    return pos @ _NED_TO_ENU.T, _matrix_to_quat(rot)


def interpolate_quat(t: np.ndarray, t_q: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Quaternions ``q`` (M, 4) sampled at ``t_q`` (M,), at the times ``t`` (T,): normalised linear
    interpolation between neighbours (sign-aligned); NaN outside [t_q[0], t_q[-1]]."""
    q = q.copy()
    for i in range(1, len(q)):  # one hemisphere, so neighbours interpolate the short way
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    out = np.stack([np.interp(t, t_q, q[:, k]) for k in range(4)], axis=1)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out[(t < t_q[0]) | (t > t_q[-1])] = np.nan
    return out


def merge_streams(streams: list[tuple[np.ndarray, dict[str, np.ndarray]]], source: str,
                  comments: tuple[str, ...] = ()) -> Log:
    """One :class:`Log` from streams sampled at their own times: (t (T_k,), {column: (T_k,)}) each;
    rows at equal times are merged, every other cell is empty (NaN). Time starts at 0."""
    streams = [(np.asarray(t, dtype=np.float64), cols) for t, cols in streams if len(t)]
    if not streams:
        raise ValueError(f"log {source}: none of the streams it should hold has a sample")
    times = np.unique(np.concatenate([t for t, _ in streams]))
    names = [n for _, cols in streams for n in cols]
    columns = {n: np.full(len(times), np.nan) for n in names}
    for t, cols in streams:
        rows = np.searchsorted(times, t)
        for name, values in cols.items():
            columns[name][rows] = values
    return make_log(times - times[0], columns, source, comments)


# -- PX4 ULog -------------------------------------------------------------------------------------

def _ulog_topic(ulog, name: str) -> dict[str, np.ndarray] | None:
    try:
        return ulog.get_dataset(name).data
    except (KeyError, IndexError, ValueError):
        return None


def read_ulog(path: str | Path) -> Log:
    """Read a PX4 ULog file into the log format (drone pose and throttle; see the module doc)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"log {path} not found")
    pyulog = _need("pyulog", "ulog")
    try:
        ulog = pyulog.ULog(str(path), message_name_filter_list=list(ULOG_TOPICS))
    except Exception as exc:  # pyulog raises plain exceptions on a damaged file
        raise ValueError(f"log {path}: not a readable ULog file ({type(exc).__name__}: {exc})") from None
    pos, att = _ulog_topic(ulog, "vehicle_local_position"), _ulog_topic(ulog, "vehicle_attitude")
    if pos is None or att is None:
        missing = [n for n, d in (("vehicle_local_position", pos), ("vehicle_attitude", att)) if d is None]
        raise ValueError(f"log {path}: ULog lacks topic(s) {', '.join(missing)} (the drone pose)")
    t_pos = pos["timestamp"] * 1e-6
    t_att = att["timestamp"] * 1e-6
    quat = interpolate_quat(t_pos, t_att, np.stack([att[f"q[{k}]"] for k in range(4)], axis=1).astype(float))
    xyz = np.stack([pos[k] for k in ("x", "y", "z")], axis=1).astype(float)
    ok = np.isfinite(quat).all(1)
    p_enu, q_enu = np.full_like(xyz, np.nan), np.full_like(quat, np.nan)
    if ok.any():
        p_enu[ok], q_enu[ok] = ned_frd_to_enu_flu(xyz[ok], quat[ok])
    streams = [(t_pos, {**dict(zip(QUAD_POS, p_enu.T, strict=True)), **dict(zip(QUAD_QUAT, q_enu.T, strict=True))})]
    comments = [f"from PX4 ULog {path.name}: vehicle_local_position, vehicle_attitude (NED/FRD -> ENU/FLU)"]
    for topic, field, sign in (("vehicle_thrust_setpoint", "xyz[2]", -1.0),
                               ("vehicle_rates_setpoint", "thrust_body[2]", -1.0),
                               ("actuator_controls_0", "control[3]", 1.0)):
        data = _ulog_topic(ulog, topic)
        if data is not None and field in data:
            streams.append((data["timestamp"] * 1e-6, {THROTTLE: sign * data[field].astype(float)}))
            comments.append(f"throttle: {'-' if sign < 0 else ''}{topic}.{field}")
            break
    return merge_streams(streams, str(path), tuple(comments))


# -- ROS 2 bags -----------------------------------------------------------------------------------

def _stamp(msg, fallback_ns: int) -> float:
    header = getattr(msg, "header", None)
    if header is not None and (header.stamp.sec or header.stamp.nanosec):
        return header.stamp.sec + 1e-9 * header.stamp.nanosec
    return 1e-9 * fallback_ns


def _position_orientation(msg) -> tuple[object, object | None]:
    """The (position, orientation) of a pose-like message (orientation None for a point)."""
    if hasattr(msg, "pose") and hasattr(msg.pose, "pose"):  # PoseWithCovarianceStamped, Odometry
        return msg.pose.pose.position, msg.pose.pose.orientation
    if hasattr(msg, "pose"):  # PoseStamped
        return msg.pose.position, msg.pose.orientation
    if hasattr(msg, "transform"):  # TransformStamped
        return msg.transform.translation, msg.transform.rotation
    if hasattr(msg, "point"):  # PointStamped
        return msg.point, None
    raise ValueError(f"{type(msg).__name__} is not a pose, transform, odometry or point message")


def read_rosbag(path: str | Path, topics: dict[str, str] | None = None) -> Log:
    """Read a ROS 2 bag into the log format. ``topics``: role ('quad', 'ball', 'throttle') -> topic,
    defaults :data:`DEFAULT_TOPICS`; a role whose topic the bag lacks is left out (the tools then say
    which columns they miss), unless no role is found at all."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"log {path} not found")
    highlevel = _need("rosbags.highlevel", "rosbag")
    wanted = {**DEFAULT_TOPICS, **(topics or {})}
    unknown = sorted(set(wanted) - set(DEFAULT_TOPICS))
    if unknown:
        raise ValueError(f"unknown topic role(s) {', '.join(unknown)}; valid: {', '.join(DEFAULT_TOPICS)}")
    bag = path.parent if path.is_file() else path
    samples: dict[str, list[tuple[float, tuple[float, ...]]]] = {role: [] for role in wanted}
    try:
        with highlevel.AnyReader([bag]) as reader:
            present = {c.topic for c in reader.connections}
            conns = [c for c in reader.connections if c.topic in wanted.values()]
            if not conns:
                raise ValueError(f"log {path}: the bag has none of the topics {', '.join(wanted.values())} "
                                 f"(it has: {', '.join(sorted(present)) or 'none'}); name yours with "
                                 "--quad-topic / --ball-topic / --throttle-topic")
            role_of = {topic: role for role, topic in wanted.items()}
            for conn, ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                role = role_of[conn.topic]
                t = _stamp(msg, ns)
                if role == "throttle":
                    samples[role].append((t, (float(msg.data),)))
                    continue
                p, q = _position_orientation(msg)
                if role == "quad":
                    if q is None:
                        raise ValueError(f"log {path}: {conn.topic} ({conn.msgtype}) has no orientation; "
                                         "the drone needs a pose")
                    samples[role].append((t, (p.x, p.y, p.z, q.w, q.x, q.y, q.z)))
                else:
                    samples[role].append((t, (p.x, p.y, p.z)))
    except highlevel.AnyReaderError as exc:
        raise ValueError(f"log {path}: not a readable ROS 2 bag ({exc})") from None
    names = {"quad": (*QUAD_POS, *QUAD_QUAT), "ball": BALL_POS, "throttle": (THROTTLE,)}
    streams = []
    for role, rows in samples.items():
        if rows:
            rows.sort()
            t = np.array([r[0] for r in rows])
            values = np.array([r[1] for r in rows], dtype=np.float64)
            streams.append((t, dict(zip(names[role], values.T, strict=True))))
    used = ", ".join(f"{role} {wanted[role]}" for role, rows in samples.items() if rows)
    return merge_streams(streams, str(path), (f"from ROS 2 bag {bag.name}: {used}",))


def is_rosbag(path: Path) -> bool:
    """A ROS 2 bag folder (with metadata.yaml) or a bag's storage file."""
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or path.suffix in (".db3", ".mcap")


def read_any_log(path: str | Path, topics: dict[str, str] | None = None) -> Log:
    """A CSV log, a PX4 ULog (``.ulg``) or a ROS 2 bag, by what ``path`` is."""
    from jugglerl.sysid.log_format import read_log

    path = Path(path)
    if path.suffix == ".ulg":
        return read_ulog(path)
    if is_rosbag(path):
        return read_rosbag(path, topics)
    return read_log(path)
