# One image for every Poise service (poise-replay, poise-learner, poise-actor, poise): Debian 12,
# the project's own setup and build scripts. Build from the repository root:
#   docker build -f deploy/Dockerfile -t poise:latest .
# UNVALIDATED: written without a Docker engine; Debian 12's package versions (libtorch-dev,
# cyclonedds-dev) may differ from the development machine's.
FROM debian:12

ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /poise
COPY scripts/setup.sh scripts/setup.sh
RUN bash scripts/setup.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN rm -rf build && bash scripts/build.sh && rm -rf build/CMakeFiles
ENV PATH=/poise/build/bin:$PATH
# Loopback config (deploy/cyclonedds.xml) is compiled in and used while CYCLONEDDS_URI is unset;
# set CYCLONEDDS_URI to a config with unicast peers to spread the services over several hosts.
CMD ["poise", "--help"]
