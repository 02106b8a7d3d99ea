"""The LCM ends both sides of the real cell's link use: a publisher that sends only when forced (the station
decides when a message leaves) and a subscriber, both with Drake's C++ serializers."""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder, TriggerType
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem


def add_publisher(builder: DiagramBuilder, lcm, channel: str, lcm_type):
    return builder.AddSystem(LcmPublisherSystem.Make(channel=channel, lcm_type=lcm_type, lcm=lcm,
                                                     use_cpp_serializer=True, publish_triggers={TriggerType.kForced}))


def add_subscriber(builder: DiagramBuilder, lcm, channel: str, lcm_type):
    return builder.AddSystem(LcmSubscriberSystem.Make(channel=channel, lcm_type=lcm_type, lcm=lcm,
                                                      use_cpp_serializer=True))
