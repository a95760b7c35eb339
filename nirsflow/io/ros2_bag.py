"""Trial logs recorded as ROS 2 bags (MCAP storage, CDR-encoded messages).

A lab running the paper's ROS 2 set-up (III, "System architecture") records
behaviour with ``ros2 bag record -s mcap``. :func:`read_ros2_bag` reads such a
bag through the topic map of ``[behaviour.ros2]``
(:class:`nirsflow.config.behaviour.Ros2BagConfig`) into the same
:class:`nirsflow.io.trial_log.TrialLog` the simulator's JSON logs give, so
:func:`nirsflow.behaviour.trial_metrics` computes the same measures from it.
Messages are decoded with the ``mcap`` ROS 2 decoder (``mcap-ros2-support``),
which builds each type from the ``ros2msg`` definition the bag carries.

Mapping (times are MCAP ``log_time``, the recorder's receive time, in s):

- pose topic (``nav_msgs/msg/Odometry``, ``geometry_msgs/msg/PoseStamped`` or
  ``PoseWithCovarianceStamped``) → ``state.position``, ``state.orientation``;
  velocities from an Odometry's twist, otherwise the time derivative of the
  position (``numpy.gradient``); ``min_clearance`` is unknown (inf).
- collision flag (``std_msgs/msg/Bool``) → ``state.in_collision`` at each pose
  sample, the last flag held (zero-order hold; false before the first); or a
  contact topic: a contact message marks the pose samples within
  ``contact_hold_s`` after it.
- command (``geometry_msgs/msg/Twist``) → ``command.issued`` and
  ``command.applied`` (the bag does not tell them apart).
- sync (``std_msgs/msg/String``) → ``sync`` rows ``EVENT[:DETAIL]``, lab tags
  renamed by ``sync_events``.
- ``trial`` and ``route`` MCAP metadata records, when present, as in the
  JSON logs; otherwise the route (centerline, target) of the config.

Haptics and viewpoint streams are empty (a lab bag may not have them).
A bag cut short is read up to the cut, with a warning, as the JSON logs are.
"""

from __future__ import annotations

import json
import logging
import os
import struct
from pathlib import Path

import numpy as np
import pandas as pd
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from ..config.behaviour import Ros2BagConfig
from ..errors import UserError
from .schemas import METADATA_ROUTE, METADATA_TRIAL
from .trial_log import (
    CommandStream,
    HapticsStream,
    StateStream,
    TrialLog,
    ViewpointStream,
)

logger = logging.getLogger(__name__)

__all__ = ["is_ros2_bag", "read_behaviour_log", "read_ros2_bag"]

_NS = 1e9
_POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped",
               "geometry_msgs/msg/PoseWithCovarianceStamped")
_TWIST_TYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")


def _mcap_file(path: Path) -> Path:
    """``path``, or the one ``*.mcap`` inside a rosbag2 folder."""
    if path.is_dir():
        found = sorted(path.glob("*.mcap"))
        if len(found) != 1:
            raise UserError(f"expected one .mcap file in the ROS 2 bag folder, found "
                            f"{len(found)}", path=path, hint="record with -s mcap, one file")
        return found[0]
    return path


def is_ros2_bag(path: str | os.PathLike) -> bool:
    """Whether an MCAP file (or rosbag2 folder) holds CDR messages (a ROS 2 bag)."""
    path = Path(path)
    if path.is_dir():
        return True
    try:
        with open(path, "rb") as f:
            for rec in StreamReader(f, record_size_limit=2**31).records:
                if isinstance(rec, Channel):
                    return rec.message_encoding == "cdr"
                if isinstance(rec, Message):
                    return False
    except (McapError, EOFError, struct.error, ValueError, OSError):
        return False
    return False


def _scan(path: Path, topics: set[str]) -> tuple[dict, dict[str, list], dict[str, str], bool]:
    """Decoded messages of ``topics`` (log time ns, message), metadata, types; cut flag."""
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, object] = {}
    out: dict[str, list] = {t: [] for t in topics}
    types: dict[str, str] = {}
    metadata: dict[str, dict] = {}
    seen_header = seen_footer = False
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, record_size_limit=2**31).records:
                if isinstance(rec, Header):
                    seen_header = True
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    if rec.topic in topics:
                        schema = schemas.get(rec.schema_id)
                        dec = factory.decoder_for(rec.message_encoding, schema)
                        if dec is None:
                            raise UserError(
                                f"topic {rec.topic} is not a ROS 2 (CDR, ros2msg) channel",
                                path=path, hint="record the bag with ros2 bag record -s mcap")
                        decoders[rec.id] = dec
                        types[rec.topic] = schema.name
                elif isinstance(rec, Message):
                    dec = decoders.get(rec.channel_id)
                    if dec is not None:
                        topic = channels[rec.channel_id].topic
                        try:
                            msg = dec(rec.data)
                        except (struct.error, IndexError, ValueError, TypeError,
                                UnicodeDecodeError, McapError) as err:
                            raise UserError(f"a {topic} message cannot be decoded ({err!r})",
                                            path=path) from None
                        out[topic].append((rec.log_time, msg))
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    seen_footer = True
        except UserError:
            raise
        except (McapError, EOFError, struct.error, ValueError, OSError):
            if not seen_header:
                raise UserError("not an MCAP file", path=path,
                                hint="pass a ROS 2 bag recorded with -s mcap") from None
    for msgs in out.values():
        msgs.sort(key=lambda it: it[0])  # stable: equal times keep file order
    return metadata, out, types, not seen_footer


def _times(msgs: list) -> np.ndarray:
    return np.array([m[0] for m in msgs], dtype=np.int64).astype(np.float64) / _NS


def _vec(v, keys: str = "xyz") -> list[float]:
    return [float(getattr(v, k)) for k in keys]


def _pose_stream(path: Path, topic: str, kind: str, msgs: list) -> StateStream:
    if kind not in _POSE_TYPES:
        raise UserError(f"pose topic {topic} is {kind}", path=path,
                        hint=f"[behaviour.ros2] pose must be one of {', '.join(_POSE_TYPES)}")
    t = _times(msgs)
    if kind == "geometry_msgs/msg/PoseStamped":
        poses = [m.pose for _, m in msgs]
    else:  # Odometry and PoseWithCovarianceStamped carry a PoseWithCovariance
        poses = [m.pose.pose for _, m in msgs]
    pos = np.array([_vec(p.position) for p in poses], float).reshape(-1, 3)
    ori = np.array([_vec(p.orientation, "xyzw") for p in poses], float).reshape(-1, 4)
    if kind == "nav_msgs/msg/Odometry":
        lin = np.array([_vec(m.twist.twist.linear) for _, m in msgs], float).reshape(-1, 3)
        ang = np.array([_vec(m.twist.twist.angular) for _, m in msgs], float).reshape(-1, 3)
    else:
        ok = len(t) >= 2 and np.all(np.diff(t) > 0)
        lin = np.gradient(pos, t, axis=0) if ok else np.zeros_like(pos)
        ang = np.zeros_like(pos)
    n = len(t)
    return StateStream(t=t, position=pos, orientation=ori, linear_velocity=lin,
                       angular_velocity=ang, in_collision=np.zeros(n, bool),
                       min_clearance=np.full(n, np.inf))


def _collision_flags(t_state: np.ndarray, cfg: Ros2BagConfig, msgs: list | None) -> np.ndarray:
    """In-collision flag at each state sample."""
    if not msgs:
        return np.zeros(len(t_state), bool)
    t = _times(msgs)
    if cfg.collision is not None:  # std_msgs/Bool, last value held
        flags = np.array([bool(m.data) for _, m in msgs], bool)
        i = np.searchsorted(t, t_state, side="right") - 1
        return np.where(i >= 0, flags[np.clip(i, 0, None)], False)
    hit = []
    for _, m in msgs:  # a contact message without a contact list counts as contact
        lst = getattr(m, "states", getattr(m, "contacts", None))
        hit.append(lst is None or len(lst) > 0)
    tc = t[np.array(hit, bool)]
    if len(tc) == 0:
        return np.zeros(len(t_state), bool)
    i = np.searchsorted(tc, t_state, side="right") - 1
    last = np.where(i >= 0, tc[np.clip(i, 0, None)], -np.inf)
    return (t_state - last) <= cfg.contact_hold_s


def _command_stream(path: Path, topic: str | None, kind: str | None, msgs: list | None
                    ) -> CommandStream:
    if not msgs:
        return CommandStream(t=np.empty(0), issued=np.empty((0, 4)), applied=np.empty((0, 4)))
    if kind not in _TWIST_TYPES:
        raise UserError(f"command topic {topic} is {kind}", path=path,
                        hint="[behaviour.ros2] command must be geometry_msgs/msg/Twist")
    tw = [m.twist if kind.endswith("TwistStamped") else m for _, m in msgs]
    cmd = np.array([[x.linear.x, x.linear.y, x.linear.z, x.angular.z] for x in tw],
                   float).reshape(-1, 4)
    return CommandStream(t=_times(msgs), issued=cmd, applied=cmd.copy())


def _sync_frame(cfg: Ros2BagConfig, msgs: list | None) -> pd.DataFrame:
    rows = []
    for t_ns, m in msgs or []:
        event, _, detail = str(m.data).strip().partition(":")
        event = event.strip()
        rows.append((t_ns / _NS, cfg.sync_events.get(event, event), detail.strip()))
    return pd.DataFrame(rows, columns=["t", "event", "detail"]).astype(
        {"t": float, "event": object, "detail": object})


def _route(path: Path, cfg: Ros2BagConfig, metadata: dict) -> dict:
    meta = metadata.get(METADATA_ROUTE)
    if meta:
        try:
            centerline = np.asarray(json.loads(meta.get("centerline", "[]")), float).reshape(-1, 3)
            target = json.loads(meta["target"]) if "target" in meta else None
            if target is not None:
                target = {"center": np.asarray(target["center"], float).reshape(3),
                          "radius": float(target["radius"])}
        except (ValueError, KeyError, TypeError) as err:
            raise UserError(f"the bag's route metadata is malformed ({err!r})", path=path) from None
    else:
        centerline = np.asarray(cfg.centerline or np.empty((0, 3)), float).reshape(-1, 3)
        target = None if cfg.target_center is None else {
            "center": np.asarray(cfg.target_center, float), "radius": float(cfg.target_radius)}
    centerline.flags.writeable = False
    return {"centerline": centerline, "target": target}


def _trial_meta(metadata: dict) -> dict:
    out = {}
    for k, v in metadata.get(METADATA_TRIAL, {}).items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v
    return out


def read_ros2_bag(path: str | os.PathLike, config: Ros2BagConfig) -> TrialLog:
    """Read a ROS 2 bag (MCAP file or rosbag2 folder) as a trial log.

    Parameters
    ----------
    path : str or PathLike
        The ``.mcap`` file, or the folder ``ros2 bag record -s mcap`` wrote.
    config : Ros2BagConfig
        The topic map and, for bags without route metadata, the route.

    Returns
    -------
    TrialLog
        ``state``, ``command`` and ``sync`` filled as in the module docstring.

    Raises
    ------
    UserError
        The file is missing or not MCAP; the pose topic is absent or of
        another type; a mapped topic is not CDR/ros2msg.
    """
    path = Path(path)
    if not path.exists():
        raise UserError("trial log not found", path=path, hint="check the path")
    path = _mcap_file(path)
    topics = {t for t in (config.pose, config.command, config.collision, config.contact,
                          config.sync) if t is not None}
    metadata, msgs, types, truncated = _scan(path, topics)
    if truncated and not any(msgs.values()):
        raise UserError("ROS 2 bag is cut short before its first complete chunk", path=path,
                        hint="re-record the trial, or recover the bag with ros2 bag reindex")
    if config.pose not in types:
        raise UserError(f"the bag has no pose topic {config.pose}", path=path,
                        hint="set [behaviour.ros2] pose to the bag's Odometry/PoseStamped topic")
    if truncated:
        logger.warning("%s: ROS 2 bag is cut short; read up to the cut", path)
    state = _pose_stream(path, config.pose, types[config.pose], msgs[config.pose])
    flag_topic = config.collision or config.contact
    collided = _collision_flags(state.t, config, msgs.get(flag_topic))
    state = StateStream(**{**vars(state), "in_collision": collided})
    command = _command_stream(path, config.command, types.get(config.command or ""),
                              msgs.get(config.command or ""))
    if config.sync is None or config.sync not in types:
        logger.warning("%s: no sync topic; the traversal cannot find trial_start or "
                       "target_reached", path)
    for stream in (state, command):
        for a in vars(stream).values():
            a.flags.writeable = False
    empty3, empty4 = np.empty((0, 3)), np.empty((0, 4))
    return TrialLog(
        path=path, trial=_trial_meta(metadata), route=_route(path, config, metadata),
        state=state, command=command,
        haptics=HapticsStream(t=np.empty(0), clearance=np.empty((0, 0)),
                              intensity=np.empty((0, 0))),
        viewpoint=ViewpointStream(t=np.empty(0), position=empty3, orientation=empty4,
                                  cost_total=np.empty(0)),
        sync=_sync_frame(config, msgs.get(config.sync or "")), truncated=truncated)


def read_behaviour_log(path: str | os.PathLike, ros2: Ros2BagConfig | None = None) -> TrialLog:
    """A trial log of either kind: a ROS 2 bag (CDR) or the simulator's JSON MCAP log.

    Raises
    ------
    UserError
        A ROS 2 bag but no ``[behaviour.ros2]`` topic map, or the errors of
        :func:`read_ros2_bag` / :func:`nirsflow.io.trial_log.read_trial_log`.
    """
    from .trial_log import read_trial_log

    path = Path(path)
    if path.exists() and is_ros2_bag(path):
        if ros2 is None:
            raise UserError("trial log is a ROS 2 bag but the analysis config has no topic map",
                            path=path, hint="add [behaviour.ros2] with at least pose = TOPIC "
                                            "(see docs/analysis.md)")
        return read_ros2_bag(path, ros2)
    return read_trial_log(path)
