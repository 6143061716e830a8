# The distributed trainer as services: one replay, one learner, two actors, from one image
# (deploy/Dockerfile), on the host network (DDS discovery over loopback, the processes' default
# network settings: docs/distributed.md, "Network settings"), with the run folder on a
# shared volume (/run/poise: stats JSON, logs, replay snapshot, learner checkpoints), and the IK
# server. Every training process reads configs/fast.yaml (same reward, state layout, ratio).
#
#   docker compose -f deploy/docker-compose.yml up --build          # POISE_DOMAIN=7 by default
#   docker compose -f deploy/docker-compose.yml up --scale actor=4
#
# Actor ids: each actor replica claims the first free slot 1..64 by holding a flock on
# /run/poise/actor-N.lock for its lifetime (the lock fd is inherited across exec), so replicas get
# distinct ids without swarm templates and a restarted replica reuses a freed id.
#
# A Compose Specification file without `version:` or `name:` (Debian's docker-compose 1.29 rejects a
# top-level `name:`; give the project name with -p): ctest's compose_config checks it with
# `docker-compose config -q`, and deploy/run_compose.sh builds and runs it under podman
# (docs/deploy.md, "Containers").

x-poise: &poise
  image: poise:latest
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  network_mode: host
  working_dir: /poise
  volumes:
    - run:/run/poise
  stop_signal: SIGTERM
  stop_grace_period: 15s
  environment:
    POISE_DOMAIN: ${POISE_DOMAIN:-7}

services:
  replay:
    <<: *poise
    restart: unless-stopped
    command:
      - sh
      - -c
      - exec poise-replay --domain "$$POISE_DOMAIN" --config configs/fast.yaml --stats /run/poise/replay.json --snapshot /run/poise/replay.snap --snapshot-every-s 60

  learner:
    <<: *poise
    restart: unless-stopped
    depends_on: [replay]
    command:
      - sh
      - -c
      - exec poise-learner --domain "$$POISE_DOMAIN" --preset fast --out /run/poise/learner --stats /run/poise/learner.json

  actor:
    <<: *poise
    restart: on-failure
    depends_on: [replay, learner]
    deploy:
      replicas: 2
    command:
      - sh
      - -c
      - |
        for i in $$(seq 1 64); do
          exec 9>"/run/poise/actor-$$i.lock"
          if flock -n 9; then
            exec poise-actor --id "$$i" --envs 2 --domain "$$POISE_DOMAIN" --config configs/fast.yaml --stats "/run/poise/actor-$$i.json"
          fi
          exec 9>&-
        done
        echo "no free actor slot in 1..64" >&2
        exit 1

  # The IK service on loopback, serving the shipped residual policy (the fast preset's robot,
  # `guarded` layout and sizes, so the learner's weights pass the server's fingerprint check) and
  # following this stack's learner, a new run: --follow-any takes its first weights although
  # their version (the learner's update count) is below the shipped policy's, then newer ones.
  ik-server:
    <<: *poise
    restart: unless-stopped
    command:
      - sh
      - -c
      - exec poise-ik-server --listen 127.0.0.1:50051 --policy models/poise_fast_residual_policy.bin --follow-training --follow-any --domain "$$POISE_DOMAIN"

volumes:
  run: {}
