"""Parameters of ``recorder_node``."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from rlt_common.params import KEY_FILE, SESSION, Params, ParamSpec, choices


class Storage(StrEnum):
    """The rosbag2 storage a bag is written in."""

    MCAP = 'mcap'
    SQLITE3 = 'sqlite3'


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('bag_path', str, '', 'Bag directory to create; it must not exist (required).'),
    ParamSpec('storage', str, 'mcap', 'rosbag2 storage plugin.', choices=choices(Storage)),
    ParamSpec('run_config_file', str, '', "JSON file with the run's full configuration, stored in the bag "
              "(custom data and the latched rlt/run_config topic); empty for none."),
    ParamSpec('discovery_period', float, 0.1, 'How often the graph is searched for new topics.', 's', 0.0, 10.0,
              exclusive_minimum=True),
    ParamSpec('history_depth', int, 1000, 'Reader history per topic: messages that may queue while the '
              'recorder is busy before the oldest is lost.', '', 1, 1000000),
    ParamSpec('stop_after_nodes', str, '', 'Comma-separated node names: stop once each has announced its '
              'publication counts (it has ended); empty: record until SIGINT or SIGTERM.'),
    ParamSpec('pace_topics', str, 'rlt/setpoints,rlt/measurements', 'Comma-separated topics whose written counts '
              'are reported on rlt/record_progress (the restart node paces its stream by them); empty for none.'),
    ParamSpec('drain_time', float, 0.3, 'Quiet time without messages before the bag is closed on a stop.', 's',
              0.0, 60.0),
    ParamSpec('stop_timeout', float, 60.0, 'On a stop signal the recording goes on until every node of '
              'stop_after_nodes has ended (announced its counts; the supervisor says when their processes have all '
              'exited): at most this long, then the bag is closed anyway.', 's', 0.0, 3600.0),
    ParamSpec('heartbeat_period', float, 0.1, "Period of this node's heartbeat on rlt/heartbeat (the restart node "
              'stops the test when it falls silent).', 's', 0.01, 10.0),
    SESSION,
    KEY_FILE,
)


@dataclass(frozen=True)
class RecorderParams(Params):
    """The parameters of ``recorder_node``, typed and frozen (one field per spec of :data:`PARAMETERS`, in order;
    descriptions, units and ranges are there). Build with :meth:`~rlt_common.params.Params.validated` or
    :meth:`~rlt_common.params.Params.from_values`."""

    SPECS = PARAMETERS

    bag_path: str
    storage: Storage
    run_config_file: str
    discovery_period: float  # s
    history_depth: int
    stop_after_nodes: str
    pace_topics: str
    drain_time: float  # s
    stop_timeout: float  # s
    heartbeat_period: float  # s
    session: int
    key_file: str
