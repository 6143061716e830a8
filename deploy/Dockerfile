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
# DDS runs on loopback unless told otherwise: --dds-interface / --dds-peers (or --set dds.*, or
# CYCLONEDDS_URI) spread the services over several hosts (docs/distributed.md, "Network settings").
CMD ["poise", "--help"]
