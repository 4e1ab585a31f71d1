"""Every wire message, by topic family; see docs/protocol.md for keys, rates and units."""

from brooks.messages.admin import Reply, ServiceInfo, SimControl, SupervisorReply, SupervisorRequest
from brooks.messages.control import (
    ArbiterStatus,
    BehaviourStatus,
    Channel,
    Command,
    Desire,
    Metric,
)
from brooks.messages.mapping import MapLines, MapPoints, MapSnapshot, Pose
from brooks.messages.sensors import Odom, Sonar, Truth
from brooks.messages.world import Clock, RobotInfo, WorldInfo

__all__ = [
    "ArbiterStatus",
    "BehaviourStatus",
    "Channel",
    "Clock",
    "Command",
    "Desire",
    "MapLines",
    "MapPoints",
    "MapSnapshot",
    "Metric",
    "Odom",
    "Pose",
    "Reply",
    "RobotInfo",
    "ServiceInfo",
    "SimControl",
    "Sonar",
    "SupervisorReply",
    "SupervisorRequest",
    "Truth",
    "WorldInfo",
]
