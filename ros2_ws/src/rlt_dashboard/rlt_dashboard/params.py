"""Parameters of ``dashboard_node``."""

from __future__ import annotations

from dataclasses import dataclass

from rlt_common.params import SESSION_MAX, Params, ParamSpec

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('bind', str, '127.0.0.1', 'Address the page is served on. Another than loopback shows the test to '
              'the network, read-only without the token.'),
    ParamSpec('port', int, 8765, 'TCP port of the page (0: a free one, said in url_file and the log).', '', 0, 65535),
    ParamSpec('token_file', str, '', "File holding the controls' token (one line; mode 0600). Empty: a new token, "
              'printed with the URL. The stop button and every control need it.'),
    ParamSpec('session', int, 0, 'The run to show (its session id). 0: the newest run in the ROS domain.', '', 0,
              SESSION_MAX),
    ParamSpec('key_file', str, '', "The run's key (rlt keygen): only authentic setpoints, measurements, targets and "
              'forces are shown, the others counted. Empty: nothing is checked (the page says so).'),
    ParamSpec('plan_file', str, '', "The run's lab-time plan (rlt run --dashboard writes it) for the time left. "
              'Empty: extrapolated from the progress.'),
    ParamSpec('url_file', str, '', 'File the URL of the page is written to once it is served (empty: none).'),
    ParamSpec('update_period', float, 0.5, 'Period of the page updates.', 's', 0.05, 10.0),
    ParamSpec('cycle_points', int, 2000, 'Most samples of a cycle kept for display (a stride keeps them).', '', 16,
              100000),
    ParamSpec('history_points', int, 2000, 'Most points of a per-step series sent to the page (each bucket keeps '
              'its extremes).', '', 16, 100000),
)


@dataclass(frozen=True)
class DashboardParams(Params):
    """The parameters of ``dashboard_node``, typed and frozen (one field per spec of :data:`PARAMETERS`)."""

    SPECS = PARAMETERS

    bind: str
    port: int
    token_file: str
    session: int
    key_file: str
    plan_file: str
    url_file: str
    update_period: float  # s
    cycle_points: int
    history_points: int
