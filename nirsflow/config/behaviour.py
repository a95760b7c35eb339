"""Behavioural-measure parameters (paper IV-B). Owned by the analyse-study work (issue 4)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ._base import StrictModel


class Ros2BagConfig(StrictModel):
    """``[behaviour.ros2]``: how a ROS 2 bag (MCAP, CDR) maps onto a trial log.

    Read by :func:`nirsflow.io.ros2_bag.read_ros2_bag`. Topics are the lab's
    own names; times are the bag's receive times (MCAP ``log_time``).

    Attributes
    ----------
    pose : str
        ``nav_msgs/msg/Odometry`` or ``geometry_msgs/msg/PoseStamped`` (or
        ``PoseWithCovarianceStamped``): the vehicle pose, in the route's frame.
    command : str, optional
        ``geometry_msgs/msg/Twist`` (or ``TwistStamped``): the operator's
        command (surge = linear.x, sway = linear.y, heave = linear.z,
        yaw = angular.z).
    collision : str, optional
        ``std_msgs/msg/Bool``: in collision while the last flag is true.
    contact : str, optional
        A contact topic of any type (e.g. ``gazebo_msgs/msg/ContactsState``): a
        message whose ``states``/``contacts`` list is non-empty (or that has no
        such list) marks contact for ``contact_hold_s``. At most one of
        ``collision`` and ``contact``.
    sync : str, optional
        ``std_msgs/msg/String`` sync tags ``EVENT`` or ``EVENT:DETAIL``.
    sync_events : dict
        The lab's tag → the project's event (``trial_start``,
        ``target_reached``, ``timeout``); tags not named pass unchanged.
    centerline : list of [x, y, z], optional
        The route centerline, m, used when the bag has no ``route`` metadata.
    target_center, target_radius : optional
        The target sphere, used when the bag has no ``route`` metadata.
    """

    pose: str
    command: str | None = None
    collision: str | None = None
    contact: str | None = None
    contact_hold_s: float = Field(0.1, gt=0)
    sync: str | None = None
    sync_events: dict[str, str] = {}
    centerline: list[tuple[float, float, float]] | None = None
    target_center: tuple[float, float, float] | None = None
    target_radius: float | None = Field(None, gt=0)

    @model_validator(mode="after")
    def _one_collision_source(self) -> Ros2BagConfig:
        if self.collision is not None and self.contact is not None:
            raise ValueError("give collision or contact, not both")
        if (self.target_center is None) != (self.target_radius is None):
            raise ValueError("give target_center and target_radius together")
        return self


class BehaviourConfig(StrictModel):
    """How trial logs become behavioural measures.

    Attributes
    ----------
    rmse_reference : {"route", "consensus"}, default="route"
        Reference polyline of the trajectory RMSE: the route centerline in each
        log's metadata (the paper's "optimal safe centerline"), or the consensus
        centerline, the point-wise median of all trials' arc-length-resampled
        paths on the same route (:func:`nirsflow.behaviour.consensus_centerline`).
    consensus_points : int, default=200
        Points of the consensus centerline.
    ros2 : Ros2BagConfig, optional
        The topic map of trial logs recorded as ROS 2 bags (``[behaviour.ros2]``);
        needed only when ``beh/`` holds ROS 2 bags.
    """

    rmse_reference: Literal["route", "consensus"] = "route"
    consensus_points: int = Field(200, ge=2)
    ros2: Ros2BagConfig | None = None
