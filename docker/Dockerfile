# Container for the RTHT-RLT graph (Debian 12, Python 3.11, ROS 2 Jazzy from PyPI wheels).
#   docker build -f docker/Dockerfile -t rtht-rlt .
#   docker run --rm -v "$PWD/results:/opt/rtht-rlt/results" rtht-rlt   # the paper's case; bags + report in ./results
#   docker run --rm rtht-rlt bash scripts/test.sh # the test suite
#   docker run --rm --network host rtht-rlt .venv/bin/rlt emulator --bind 0.0.0.0   # a controller emulator host
# Several containers on one host form one graph with --network host and the same ROS_DOMAIN_ID
# (set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to reach other hosts).
# libblas3/liblapack3: OpenSeesPy links against them (its wheel also bundles copies, which scripts/env.sh
# puts last on LD_LIBRARY_PATH for hosts without them).
FROM debian:12-slim
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        python3 python3-venv python3-dev cmake g++ make ca-certificates libblas3 liblapack3 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/rtht-rlt
COPY . .
RUN RLT_PYTHON=/usr/bin/python3 bash scripts/setup.sh
CMD ["bash", "scripts/run.sh"]
