"""ROS 2 bags (MCAP storage, CDR) as trial logs: written with ``rosbags``, read with mcap-ros2.

The bags are written by ``rosbags`` (its own CDR serialiser and MCAP storage
plugin, independent of the ``mcap_ros2`` decoder the reader uses) from a
trajectory whose measures are known in closed form: a straight run at
constant speed, a fixed lateral offset from the centerline, a collision of
known length.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from nirsflow.behaviour import trial_metrics
from nirsflow.config import AnalysisConfig
from nirsflow.config.behaviour import BehaviourConfig, Ros2BagConfig
from nirsflow.errors import UserError
from nirsflow.io.ros2_bag import is_ros2_bag, read_behaviour_log, read_ros2_bag
from nirsflow.io.study_folder import discover_study
from nirsflow.study import study_trials

# the trajectory: x = SPEED * (t - T0) from T0 to T1, y = OFFSET, z = -1; collision in [C0, C1)
T_BAG0, T0, T1, T_END = 100.0, 102.0, 122.0, 124.0
SPEED, OFFSET, RATE = 0.5, 0.3, 20.0
C0, C1 = 107.0, 109.0
CENTERLINE = [(-5.0, 0.0, -1.0), (20.0, 0.0, -1.0)]
NS = 1_000_000_000

CONTACTS_MSG = "std_msgs/Header header\nstring[] contacts\n"


def _typestore():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(CONTACTS_MSG, "lab_msgs/msg/Contacts"))
    return ts


def _header(ts, t):
    return ts.types["std_msgs/msg/Header"](
        stamp=ts.types["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round(t % 1 * 1e9))),
        frame_id="map")


def write_bag(folder: Path, *, pose_type="odom", collision="bool", sync_tags=None) -> Path:
    """A rosbag2 folder (MCAP storage) of the known trajectory."""
    ts = _typestore()
    T = ts.types
    vec = T["geometry_msgs/msg/Vector3"]
    pt, quat = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    pose_cls = T["geometry_msgs/msg/Pose"]
    t = T_BAG0 + np.arange(int((T_END - T_BAG0) * RATE) + 1) / RATE
    sync_tags = sync_tags or [(T0, "trial_start"), (T1, "target_reached")]
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        if pose_type == "odom":
            c_pose = w.add_connection("/bluerov2/odom", "nav_msgs/msg/Odometry", typestore=ts)
        else:
            c_pose = w.add_connection("/bluerov2/pose", "geometry_msgs/msg/PoseStamped",
                                      typestore=ts)
        c_cmd = w.add_connection("/bluerov2/cmd_vel", "geometry_msgs/msg/Twist", typestore=ts)
        c_sync = w.add_connection("/experiment/sync", "std_msgs/msg/String", typestore=ts)
        if collision == "bool":
            c_col = w.add_connection("/bluerov2/in_collision", "std_msgs/msg/Bool", typestore=ts)
        else:
            c_col = w.add_connection("/bluerov2/contacts", "lab_msgs/msg/Contacts", typestore=ts)
        c_other = w.add_connection("/rosout_like", "std_msgs/msg/String", typestore=ts)
        for ti in t:
            x = SPEED * float(np.clip(ti - T0, 0.0, T1 - T0))
            moving = T0 <= ti < T1
            pose = pose_cls(position=pt(x=x - 5.0, y=OFFSET, z=-1.0),
                            orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0))
            if pose_type == "odom":
                cov = np.zeros(36)
                msg = T["nav_msgs/msg/Odometry"](
                    header=_header(ts, ti), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](
                            linear=vec(x=SPEED if moving else 0.0, y=0.0, z=0.0),
                            angular=vec(x=0.0, y=0.0, z=0.0)), covariance=cov))
            else:
                msg = T["geometry_msgs/msg/PoseStamped"](header=_header(ts, ti), pose=pose)
            tn = int(round(ti * NS))
            w.write(c_pose, tn, ts.serialize_cdr(msg, c_pose.msgtype))
            cmd = T["geometry_msgs/msg/Twist"](linear=vec(x=0.8 if moving else 0.0, y=0.1, z=-0.2),
                                               angular=vec(x=0.0, y=0.0, z=0.05))
            w.write(c_cmd, tn + 1, ts.serialize_cdr(cmd, c_cmd.msgtype))
            w.write(c_other, tn + 2, ts.serialize_cdr(T["std_msgs/msg/String"](data="noise"),
                                                      c_other.msgtype))
            in_col = C0 <= ti < C1
            if collision == "bool":
                w.write(c_col, tn, ts.serialize_cdr(T["std_msgs/msg/Bool"](data=in_col),
                                                    c_col.msgtype))
            else:  # a contact sensor publishing every sample, with the contacts it sees
                m = T["lab_msgs/msg/Contacts"](header=_header(ts, ti),
                                               contacts=["wall"] if in_col else [])
                w.write(c_col, tn, ts.serialize_cdr(m, c_col.msgtype))
        for ti, tag in sync_tags:
            w.write(c_sync, int(round(ti * NS)),
                    ts.serialize_cdr(T["std_msgs/msg/String"](data=tag), c_sync.msgtype))
    return folder


def topic_map(**kw) -> Ros2BagConfig:
    base = {"pose": "/bluerov2/odom", "command": "/bluerov2/cmd_vel",
            "collision": "/bluerov2/in_collision", "sync": "/experiment/sync",
            "centerline": CENTERLINE, "target_center": (5.0, 0.3, -1.0), "target_radius": 0.5}
    return Ros2BagConfig.model_validate({**base, **kw})


# the closed-form measures of the trajectory (sampled at RATE; collision held sample to sample)
EXPECTED = {"completion_time_s": T1 - T0, "path_length_m": SPEED * (T1 - T0),
            "average_speed_m_s": SPEED, "rmse_m": OFFSET,
            "collision_rate_pct": 100.0 * (C1 - C0) / (T1 - T0)}


def _check(m):
    assert m["complete"]
    for k, v in EXPECTED.items():
        assert m[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k


@pytest.fixture(scope="module")
def odom_bag(tmp_path_factory):
    return write_bag(tmp_path_factory.mktemp("bags") / "sub-01_task-teleop_run-01_beh")


def test_odometry_bag_gives_the_known_measures(odom_bag):
    log = read_ros2_bag(odom_bag, topic_map())
    n = int((T_END - T_BAG0) * RATE) + 1
    assert log.state.t.shape == (n,) and log.state.t[0] == pytest.approx(T_BAG0)
    assert log.state.position[0] == pytest.approx([-5.0, OFFSET, -1.0])
    assert log.state.orientation[0] == pytest.approx([0, 0, 0, 1])
    moving = (log.state.t >= T0) & (log.state.t < T1)
    assert np.allclose(log.state.linear_velocity[moving, 0], SPEED)
    assert log.command.issued.shape == (n, 4)
    assert log.command.issued[moving][0] == pytest.approx([0.8, 0.1, -0.2, 0.05])
    assert list(log.sync.event) == ["trial_start", "target_reached"]
    assert log.sync.t.tolist() == pytest.approx([T0, T1])
    assert log.route["centerline"].shape == (2, 3) and log.route["target"]["radius"] == 0.5
    assert not log.truncated
    _check(trial_metrics(log))


def test_pose_stamped_with_contact_topic_and_renamed_tags(tmp_path):
    bag = write_bag(tmp_path / "bag", pose_type="pose", collision="contacts",
                    sync_tags=[(T0, "GO:run 1"), (T1, "GOAL")])
    cfg = topic_map(pose="/bluerov2/pose", collision=None, contact="/bluerov2/contacts",
                    contact_hold_s=0.5 / RATE,
                    sync_events={"GO": "trial_start", "GOAL": "target_reached"})
    log = read_ros2_bag(bag, cfg)
    assert log.sync.detail.tolist() == ["run 1", ""]
    moving = (log.state.t > T0 + 0.1) & (log.state.t < T1 - 0.1)
    assert np.allclose(log.state.linear_velocity[moving], [SPEED, 0, 0])  # d/dt of the pose
    _check(trial_metrics(log))


def test_single_mcap_file_and_dispatch(odom_bag, tmp_path):
    mcap = next(odom_bag.glob("*.mcap"))
    assert is_ros2_bag(mcap) and is_ros2_bag(odom_bag)
    _check(trial_metrics(read_behaviour_log(mcap, topic_map())))
    with pytest.raises(UserError, match=r"ROS 2 bag but the analysis config has no topic map"):
        read_behaviour_log(mcap, None)


def test_the_same_trial_as_a_json_log_gives_the_same_measures(odom_bag, tmp_path):
    """The simulator's JSON log of the same trajectory: same measures, dispatched by content."""
    from sim.trial_log_writer import TrialLogWriter

    bag = read_ros2_bag(odom_bag, topic_map())
    path = tmp_path / "sub-01_task-teleop_run-01_beh.mcap"
    route = {"centerline": [list(p) for p in CENTERLINE],
             "target": {"center": [5.0, 0.3, -1.0], "radius": 0.5}}
    with TrialLogWriter(path, trial={}, route=route) as w:
        for ti, event in zip(bag.sync.t, bag.sync.event):
            w.sync(int(round(ti * NS)), event)
        s = bag.state
        for i, ti in enumerate(s.t):
            w.state(int(round(ti * NS)), position=s.position[i], orientation=s.orientation[i],
                    linear_velocity=s.linear_velocity[i], angular_velocity=s.angular_velocity[i],
                    in_collision=bool(s.in_collision[i]), min_clearance=1.0)
    assert not is_ros2_bag(path)
    m_json = trial_metrics(read_behaviour_log(path, topic_map()))
    m_bag = trial_metrics(bag)
    for k in EXPECTED:
        assert m_json[k] == pytest.approx(m_bag[k], rel=1e-12), k


def test_bag_errors_are_one_line_user_errors(odom_bag, tmp_path):
    with pytest.raises(UserError, match="no pose topic /nope"):
        read_ros2_bag(odom_bag, topic_map(pose="/nope"))
    with pytest.raises(UserError, match="pose topic /bluerov2/cmd_vel is geometry_msgs/msg/Twist"):
        read_ros2_bag(odom_bag, topic_map(pose="/bluerov2/cmd_vel"))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(UserError, match="not an MCAP file"):
        read_ros2_bag(bad, topic_map())
    with pytest.raises(ValueError, match="collision or contact"):
        topic_map(contact="/c")


def test_cut_bag_reads_up_to_the_cut(odom_bag, tmp_path, caplog):
    data = next(odom_bag.glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: data.rindex(b"rosbag2") + 200])  # summary and footer lost
    with caplog.at_level(logging.WARNING):
        log = read_ros2_bag(cut, topic_map())
    assert log.truncated and "cut short" in caplog.text
    _check(trial_metrics(log))
    cut.write_bytes(data[: len(data) // 2])  # inside the only chunk
    with pytest.raises(UserError, match="cut short before its first complete chunk"):
        read_ros2_bag(cut, topic_map())


def test_analyse_study_behaviour_reads_bags_through_the_config(odom_bag, tmp_path):
    """Study discovery finds rosbag2 folders in beh/; study_trials uses [behaviour.ros2]."""
    import shutil

    sub = tmp_path / "study" / "sub-01"
    (sub / "nirs").mkdir(parents=True)
    (sub / "nirs" / "sub-01_task-teleop_nirs.snirf").write_bytes(b"")
    pd.DataFrame({"onset": [10.0, 60.0], "duration": [20.0, 20.0],
                  "trial_type": ["haptic/0.5", "exocentric/0"], "run": [1, 2]}).to_csv(
        sub / "nirs" / "sub-01_task-teleop_events.tsv", sep="\t", index=False)
    shutil.copytree(odom_bag, sub / "beh" / "sub-01_task-teleop_run-01_beh")
    (sub / "beh").mkdir(exist_ok=True)
    shutil.copy(next(odom_bag.glob("*.mcap")), sub / "beh" / "sub-01_task-teleop_run-02_beh.mcap")
    (tmp_path / "study" / "rois.toml").write_text('[rois]\nA = ["S1_D1"]\n')
    study = discover_study(tmp_path / "study")
    assert sorted(study.participants[0].logs) == [1, 2]
    cfg = AnalysisConfig.model_validate({"behaviour": {"ros2": json.loads(
        topic_map().model_dump_json())}})
    trials = study_trials(study, config=cfg.behaviour)
    assert trials.modality.tolist() == ["haptic", "exocentric"]
    for _, row in trials.iterrows():
        for k, v in EXPECTED.items():
            assert row[k] == pytest.approx(v, rel=1e-6), k
    with pytest.raises(UserError, match="no topic map"):
        study_trials(study, config=BehaviourConfig())
