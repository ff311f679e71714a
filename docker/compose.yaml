# A run across hosts in containers (docs/multi_host.md): the numerical host, the lab host (restart node,
# actuator node bridged over UDP, recorder) and the controller emulator, on one bridge network. Before it:
#   docker build -f docker/Dockerfile -t rtht-rlt .
#   mkdir -p run && .venv/bin/rlt keygen run/run.key && .venv/bin/rlt session run/run.session
#   docker compose -f docker/compose.yaml up --abort-on-container-exit      # results in ./results/
# A new run needs a new session file (rlt session run/run.session --force). The containers reach each other
# over UDP only (fastdds_hosts.xml, which rlt uses for every multi-host participant): no shared memory, so
# no ipc: host is needed. tests/e2e/test_multi_host.py runs these three services' commands and environment,
# read from this file, in Linux network namespaces.
x-rlt: &rlt
  image: rtht-rlt
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-17}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    ROS_STATIC_PEERS: "${ROS_STATIC_PEERS:-}"
  volumes:
    - ../run:/run-files:ro
    - ../results:/opt/rtht-rlt/results
  networks: [rlt]

services:
  numerical:
    <<: *rlt
    command: [".venv/bin/rlt", "node", "numerical_node", "--case", "paper-simulation", "--method", "rlt",
              "--duration", "${RLT_DURATION:-2}", "--session-file", "/run-files/run.session",
              "--key-file", "/run-files/run.key", "--out", "results/numerical"]
  controller:
    <<: *rlt
    # the case's actuator parameters for the emulator's model (rlt node --print writes them), then the emulator
    command: ["sh", "-c", ".venv/bin/rlt node actuator_node --case paper-simulation --method rlt --duration
              ${RLT_DURATION:-2} --session-file /run-files/run.session --key-file /run-files/run.key --out
              results/controller --print && exec .venv/bin/rlt emulator --bind 0.0.0.0 --port 47000 --key-file
              /run-files/run.key --params-file results/controller/params/rlt.actuator_node.yaml"]
  lab:
    <<: *rlt
    depends_on: [numerical, controller]
    command: [".venv/bin/rlt", "run", "paper-simulation", "--method", "rlt", "--duration", "${RLT_DURATION:-2}",
              "--remote", "numerical_node", "--backend", "udp", "--controller", "controller:47000",
              "--set", "actuator_node.controller_key_file=/run-files/run.key",
              "--session-file", "/run-files/run.session", "--key-file", "/run-files/run.key", "--out", "results/lab"]

networks:
  rlt: {}
