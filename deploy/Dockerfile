# One image for every Poise service (poise-replay, poise-learner, poise-actor, poise): Debian 12,
# the project's own setup and build scripts. Build from the repository root:
#   docker build -f deploy/Dockerfile -t poise:latest .
# or, with podman and no registry (a debootstrap base image): deploy/run_compose.sh
# (docs/deploy.md, "Containers"). .dockerignore keeps build trees, runs/ and .git out of the context.
FROM debian:12

ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /poise
COPY scripts/setup.sh scripts/setup.sh
# The services need no browser: the web view's test tools are left out.
RUN POISE_SETUP_WEB=0 bash scripts/setup.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN rm -rf build && bash scripts/build.sh && rm -rf build/CMakeFiles
ENV PATH=/poise/build/bin:$PATH
# The build tree is /poise, so the compiled-in models folder is /poise/models; said explicitly.
ENV POISE_MODELS_DIR=/poise/models
# DDS runs on loopback unless told otherwise: --dds-interface / --dds-peers (or --set dds.*, or
# CYCLONEDDS_URI) spread the services over several hosts (docs/distributed.md, "Network settings").
CMD ["poise", "--help"]
