"""The DDS link to a Unitree robot: `rt/lowcmd` written, `rt/lowstate` read (the `unitree` extra).

`DdsLink` is the `RobotLink` of `UnitreeG1Backend` over Cyclone DDS. `receive` waits (a DDS
WaitSet, no polling) until at least one `LowState_` sample is there and returns every waiting one
as a `LOW_STATE` record, oldest first: the backend keeps the newest genuine one, so a gateway that
fell behind a free-running robot acts on the present. Reliability: the command writer is
reliable; the state reader is best-effort by default, which matches whatever the robot's writer
offers, and reliable when asked (lockstep with the stand-in, whose writer is reliable: a lost state
would stall the lockstep loop).
"""

# no `from __future__ import annotations`: Cyclone DDS reads the field types at run time
import numpy as np
from cyclonedds.core import ReadCondition, SampleState, WaitSet
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from . import unitree_dds as dds


class DdsLink:
    """`RobotLink` over DDS domain `domain` (loopback only with `loopback`)."""

    def __init__(self, domain: int, loopback: bool = False, reliable_state: bool = False):
        if not 0 <= domain <= 232:
            raise ValueError(f"DDS domain {domain} outside 0..232")
        self._domain = Domain(domain, config=dds.loopback_config(domain)) if loopback else None
        self.participant = p = DomainParticipant(domain)
        reliability = Policy.Reliability.Reliable(duration(seconds=1)) if reliable_state else (
            Policy.Reliability.BestEffort
        )  # fmt: skip
        self.reader = DataReader(
            p, Topic(p, dds.LOWSTATE_TOPIC, dds.LowState_), qos=Qos(reliability, Policy.History.KeepLast(16))
        )
        self.writer = DataWriter(
            p,
            Topic(p, dds.LOWCMD_TOPIC, dds.LowCmd_),
            qos=Qos(Policy.Reliability.Reliable(duration(seconds=1))),
        )
        self.waitset = WaitSet(p)
        self.waitset.attach(ReadCondition(self.reader, SampleState.NotRead))

    def send(self, cmd: np.ndarray) -> None:
        self.writer.write(dds.lowcmd_to_dds(cmd))

    def receive(self, timeout_s: float) -> list[np.ndarray]:
        samples = dds.take_valid(self.reader)
        if not samples:
            self.waitset.wait(duration(seconds=timeout_s))
            samples = dds.take_valid(self.reader)
        return [dds.lowstate_from_dds(m) for m in samples]

    def matched(self) -> bool:
        """Whether a robot reads our commands and writes states we read."""
        return (
            self.writer.get_publication_matched_status().current_count > 0
            and self.reader.get_subscription_matched_status().current_count > 0
        )
