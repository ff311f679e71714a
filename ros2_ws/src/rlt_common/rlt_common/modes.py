"""The modes the whole graph shares, as enums (their values are the parameters' strings).

``StrEnum`` members equal their strings, so a YAML or ROS parameter value converts with ``ClockMode(value)``
and a bag or report that stored the string still reads back.
"""

from __future__ import annotations

from enum import StrEnum


class ClockMode(StrEnum):
    """How the test's time runs."""

    #: Unpaced and flow-controlled: the graph runs as fast as it can (simulation).
    ACCELERATED = 'accelerated'
    #: The 1 kHz wall clock: the specimen is loaded in real time.
    REALTIME = 'realtime'


class Method(StrEnum):
    """How the restart node loads the specimen."""

    #: Restart loading: every target reloads the whole history from the initial state.
    RLT = 'rlt'
    #: Conventional real-time hybrid testing: one step at a time, no restarts.
    RTHT = 'rtht'
