"""Topic and service names of the graph (relative names: a namespace or remapping moves them together)."""

TARGET = 'rlt/target'                  # rlt_msgs/LoadingTarget, numerical -> restart
SETPOINTS = 'rlt/setpoints'            # rlt_msgs/SetpointBlock, restart -> actuator
MEASUREMENTS = 'rlt/measurements'      # rlt_msgs/MeasurementBlock, actuator -> restart
RESTORING_FORCE = 'rlt/restoring_force'  # rlt_msgs/RestoringForce, restart -> numerical
NUMERICAL_STATE = 'rlt/numerical_state'  # rlt_msgs/NumericalState, numerical
STATUS = 'rlt/status'                  # rlt_msgs/TestStatus, every node
CLOCK = '/clock'                       # rosgraph_msgs/Clock, test time (accelerated mode), restart node
START = 'rlt/start'                    # rlt_msgs/Command (proved), numerical node (when wait_for_start is true)
PUBLICATION_COUNTS = 'rlt/publication_counts'  # rlt_msgs/PublicationCount, every node, once at its end
RUN_CONFIG = 'rlt/run_config'          # std_msgs/String (JSON), recorder: the run's full configuration
RECORD_PROGRESS = 'rlt/record_progress'  # rlt_msgs/RecordProgress, recorder -> restart (flow control of the record)
DIAGNOSTICS = '/diagnostics'           # diagnostic_msgs/DiagnosticArray, real-time stream timing (restart, actuator)
HEARTBEAT = 'rlt/heartbeat'            # rlt_msgs/Heartbeat, every node, every heartbeat_period
STOP = 'rlt/stop'                      # rlt_msgs/Command (proved), restart node: operator stop (controlled abort)
ABORT_SETPOINTS = 'rlt/abort_setpoints'        # rlt_msgs/SetpointBlock, actuator: the return to rest after an abort
ABORT_MEASUREMENTS = 'rlt/abort_measurements'  # rlt_msgs/MeasurementBlock, actuator: what was measured during it
