#!/usr/bin/env bash
# Builds the Poise image and runs deploy/docker-compose.yml for real with podman (no Docker engine,
# no image registry), checks that the distributed trainer and the IK server work, and tears it all
# down. Debian 12, as root. Idempotent: installs only what is missing, reuses the debootstrap base
# image and podman's layer cache. docs/deploy.md, "Containers".
#
#   deploy/run_compose.sh                 # build (cached), up, check (<= 10 min), down
#   POISE_CHECK_S=900 POISE_ACTORS=4 deploy/run_compose.sh
#
# Settings (environment): POISE_DOMAIN (DDS domain, the compose file's default 7),
# POISE_ACTORS (actor replicas, 2), POISE_MIN_S (run at least this long before judging, 60),
# POISE_CHECK_S (bounded wait for the checks, 600),
# POISE_BUILD_TIMEOUT_S (image build, 5400), POISE_SKIP_BUILD=1 (reuse poise:latest as it is),
# POISE_WORK (scratch folder, /var/tmp/poise-compose).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
COMPOSE_FILE=deploy/docker-compose.yml
PROJECT=poise
# The services share the host's network (network_mode: host), so DDS on loopback reaches every
# process of this host on the same domain. Domain 7 lies in the IK service test's 1..39, whose only
# DDS traffic is one weights message that this stack's actors reject by fingerprint; the DDS
# integration and launcher tests (40..232) run whole trainers: do not pick their domains while
# ctest runs here. The checks below name any foreign actor ids the replay saw.
export POISE_DOMAIN=${POISE_DOMAIN:-7}
ACTORS=${POISE_ACTORS:-2}
MIN_S=${POISE_MIN_S:-60}
CHECK_S=${POISE_CHECK_S:-600}
BUILD_TIMEOUT_S=${POISE_BUILD_TIMEOUT_S:-5400}
WORK=${POISE_WORK:-/var/tmp/poise-compose}
SOCK=/run/podman/podman.sock
export DOCKER_HOST=unix://$SOCK
export COMPOSE_HTTP_TIMEOUT=300

say() { echo "run_compose: $*"; }
die() { echo "run_compose: FAILED: $*" >&2; exit 1; }
[ "$(id -u)" -eq 0 ] || die "run as root (rootful podman; rootless would also need uidmap, slirp4netns, fuse-overlayfs)"
mkdir -p "$WORK"
t_start=$(date +%s)

# ---- packages (only what is missing; --no-install-recommends keeps docker.io out) ----
PKGS=(podman runc conmon containernetworking-plugins iptables docker-compose debootstrap)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  say "installing ${missing[*]}"
  DEBIAN_FRONTEND=noninteractive apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# ---- podman settings: the two traps of this kernel (cgroup v1/hybrid, RLIMIT_NOFILE) ----
# runc, asked for podman's default nofile=1048576, fails with "error setting rlimits for ready
# process: error setting rlimit type 7: operation not permitted"; no default ulimits = the
# caller's. crun refuses the hybrid cgroup layout, so runc is the runtime. A drop-in, so an
# existing containers.conf keeps its own settings.
mkdir -p /etc/containers/containers.conf.d
cat > /etc/containers/containers.conf.d/50-poise.conf <<'EOF'
# Written by deploy/run_compose.sh (docs/deploy.md, "Containers").
[containers]
default_ulimits = []

[engine]
runtime = "runc"
EOF

# ---- cleanup on every exit ----
service_pid=""
build_pid=""
stack_up=0
cleanup() {
  local rc=$?
  set +e
  [ -n "$build_pid" ] && kill "$build_pid" 2> /dev/null && wait "$build_pid" 2> /dev/null
  if [ "$stack_up" = 1 ]; then
    say "tearing down (docker-compose down -v)"
    cids=$(podman ps -a -q --no-trunc --filter "label=com.docker.compose.project=$PROJECT")
    docker-compose -f "$COMPOSE_FILE" -p "$PROJECT" down -v --remove-orphans > "$WORK/down.log" 2>&1 ||
      { cat "$WORK/down.log"; podman pod rm -f -a > /dev/null 2>&1; }
    # Whatever the compat API left behind under this project's label.
    ids=$(podman ps -a -q --filter "label=com.docker.compose.project=$PROJECT")
    [ -n "$ids" ] && podman rm -f $ids > /dev/null 2>&1
    podman volume rm -f "${PROJECT}_run" > /dev/null 2>&1
    # An exec through the compat API leaves its conmon waiting 300 s (--exit-delay) for a status
    # query; the containers are gone, so end those conmons (by the container id they name).
    for cid in $cids; do
      for pid in $(pgrep -f "conmon .*-c $cid"); do kill "$pid" 2> /dev/null; done
    done
  fi
  if [ -n "$service_pid" ]; then
    kill "$service_pid" 2> /dev/null
    wait "$service_pid" 2> /dev/null
    rm -f "$SOCK"
  fi
  [ -d "$WORK/rootfs" ] && rm -rf "$WORK/rootfs"
  say "done in $(( $(date +%s) - t_start )) s (exit $rc)"
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# ---- base image debian:12 from a debootstrap rootfs (no registry) ----
# The mirror apt uses here: the first Debian URI in /etc/apt/sources.list* serving bookworm.
mirror_for() {  # SUITE -> URI
  local files=()
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do [ -f "$f" ] && files+=("$f"); done
  [ ${#files[@]} -gt 0 ] || return 0
  awk -v suite="$1" '
    /^deb / { for (i = 2; i <= NF; i++) if ($i ~ /^[a-z]+:\/\//) { if ($(i + 1) == suite) { print $i; exit } break } }
    /^URIs:/ { uri = $2 } /^Suites:/ { for (i = 2; i <= NF; i++) if ($i == suite && uri != "") { print uri; exit } }
    /^$/ { uri = "" }' "${files[@]}" | head -1 || true
}
if podman image exists debian:12; then
  say "base image debian:12 present"
else
  MIRROR=$(mirror_for bookworm)
  [ -n "$MIRROR" ] || die "no Debian bookworm mirror found in /etc/apt/sources.list*"
  SECURITY=$(mirror_for bookworm-security)
  say "debootstrap --variant=minbase bookworm from $MIRROR"
  rm -rf "$WORK/rootfs"
  include=()
  case "$MIRROR" in https:*) include=(--include=ca-certificates) ;; esac
  debootstrap --variant=minbase "${include[@]}" bookworm "$WORK/rootfs" "$MIRROR" > "$WORK/debootstrap.log" 2>&1 ||
    { tail -20 "$WORK/debootstrap.log"; die "debootstrap failed (log: $WORK/debootstrap.log)"; }
  { echo "deb $MIRROR bookworm main"
    grep -qs bookworm-updates /etc/apt/sources.list /etc/apt/sources.list.d/* && echo "deb $MIRROR bookworm-updates main"
    [ -n "$SECURITY" ] && echo "deb $SECURITY bookworm-security main"
  } > "$WORK/rootfs/etc/apt/sources.list"
  rm -rf "$WORK/rootfs/var/cache/apt/archives/"*.deb "$WORK/rootfs/var/lib/apt/lists/"*
  tar -C "$WORK/rootfs" -c . | podman import - debian:12 > /dev/null
  rm -rf "$WORK/rootfs"
  say "base image debian:12 imported"
fi

# ---- the image (podman build: host network for apt, the layer cache, a log to poll) ----
if [ "${POISE_SKIP_BUILD:-0}" = 1 ] && podman image exists poise:latest; then
  say "POISE_SKIP_BUILD=1: using poise:latest as it is"
  build_s=0
else
  say "building poise:latest from deploy/Dockerfile (compiles the project: ~20+ min on 2 cores; log $WORK/build.log)"
  b0=$(date +%s)
  timeout "$BUILD_TIMEOUT_S" podman build --network host --pull=never -f deploy/Dockerfile -t poise:latest . > "$WORK/build.log" 2>&1 &
  build_pid=$!
  while kill -0 "$build_pid" 2> /dev/null; do
    sleep 30
    say "  build $(( $(date +%s) - b0 )) s: $(grep -E '^(STEP|\[)' "$WORK/build.log" | tail -1 | cut -c1-100)"
  done
  wait "$build_pid" || { build_pid="";  tail -40 "$WORK/build.log"; die "image build failed or timed out (${BUILD_TIMEOUT_S} s; log $WORK/build.log)"; }
  build_pid=""
  build_s=$(( $(date +%s) - b0 ))
  say "image built in $build_s s"
fi
# The binaries find models/ via POISE_MODELS_DIR (or the compiled-in build-tree path, /poise/models).
podman run --rm poise:latest sh -c 'echo "POISE_MODELS_DIR=$POISE_MODELS_DIR"; ls "$POISE_MODELS_DIR"/poise_fast_residual_policy.bin "$POISE_MODELS_DIR"/poise_humanoid.yaml && poise robot > /dev/null && echo "models ok"' ||
  die "the image has no usable models folder"

# ---- podman's Docker-compatible socket ----
mkdir -p /run/podman
rm -f "$SOCK"
podman system service --time=0 "unix://$SOCK" > "$WORK/podman-service.log" 2>&1 &
service_pid=$!
for _ in $(seq 1 50); do [ -S "$SOCK" ] && break; sleep 0.2; done
[ -S "$SOCK" ] || die "podman system service did not create $SOCK ($(cat "$WORK/podman-service.log"))"
docker-compose -f "$COMPOSE_FILE" config -q

# ---- up ----
stack_up=1
docker-compose -f "$COMPOSE_FILE" -p "$PROJECT" down -v --remove-orphans > /dev/null 2>&1 || true  # a previous run's leftovers
say "up: docker-compose -f $COMPOSE_FILE -p $PROJECT up -d --no-build --scale actor=$ACTORS (domain $POISE_DOMAIN)"
docker-compose -f "$COMPOSE_FILE" -p "$PROJECT" up -d --no-build --scale "actor=$ACTORS"
docker-compose -f "$COMPOSE_FILE" -p "$PROJECT" ps
VOL=$(podman volume inspect "${PROJECT}_run" --format '{{.Mountpoint}}')

# ---- checks, within CHECK_S ----
c0=$(date +%s)
figures() {  # prints one line per figure; exit 0 when every check holds
  /usr/bin/python3 - "$VOL" "$ACTORS" <<'PY'
import glob, json, os, sys
vol, actors = sys.argv[1], int(sys.argv[2])
def load(p):
    try:
        with open(p) as f: return json.load(f)
    except Exception: return None
ok = True
r = load(os.path.join(vol, "replay.json")) or {}
per = r.get("per_actor", {})
l = load(os.path.join(vol, "learner.json")) or {}
print(f"learner: updates {l.get('updates', 0)}, weights version {l.get('weights_version', 0)}, published {l.get('weights_published', 0)}")
ok &= l.get("updates", 0) > 0
versions = {}
for p in sorted(glob.glob(os.path.join(vol, "actor-*.json"))):
    a = load(p) or {}
    versions[a.get("id", p)] = a.get("policy_version", 0)
    print(f"actor {a.get('id')}: steps {a.get('steps', 0)}, published {a.get('published_transitions', 0)}, policy version {a.get('policy_version', 0)}, weights rejected {json.dumps(a.get('weights_rejected', {}))}")
ok &= len([v for v in versions.values() if v > 0]) >= actors
ours = {str(k) for k in versions}
print(f"replay: inserted {r.get('inserted', 0)}, per actor " + ", ".join(f"{k}: {per.get(k, 0)}" for k in sorted(ours)) +
      f", rejected {json.dumps(r.get('rejected', {}))}")
foreign = {k: v for k, v in per.items() if k not in ours}
if foreign: print(f"WARNING: foreign actors on this DDS domain (another process of this host): {json.dumps(foreign)}")
ok &= len(ours) >= actors and all(per.get(k, 0) > 0 for k in ours)
sys.exit(0 if ok else 1)
PY
}
ik_query() {
  local q=(poise ik --server 127.0.0.1:50051 --hand right --goal 0.15 -0.12 0.55)
  docker-compose -f "$COMPOSE_FILE" -p "$PROJECT" exec -T ik-server "${q[@]}" 2> "$WORK/exec.err" ||
    { echo "(docker-compose exec: $(tail -1 "$WORK/exec.err"); podman exec instead)"; podman exec "${PROJECT}_ik-server_1" "${q[@]}"; }
}
training_ok=0
while [ $(( $(date +%s) - c0 )) -lt "$CHECK_S" ]; do
  sleep 20
  if [ $(( $(date +%s) - c0 )) -ge "$MIN_S" ] && figures > "$WORK/figures.txt"; then training_ok=1; break; fi
  figures > "$WORK/figures.txt" || true
  say "  $(( $(date +%s) - c0 )) s: $(tr '\n' ';' < "$WORK/figures.txt" | cut -c1-220)"
done
check_s=$(( $(date +%s) - c0 ))
echo "---- figures after $check_s s ----"
figures || true
ik_out=$(ik_query 2>&1) || true
echo "ik: $ik_out"
# The IK server takes the learner's first weights in place of its file's policy, then every newer
# version; a fingerprint rejection means the compose file serves a policy of another layout or
# robot than the learner's.
ik_log=$(podman logs "${PROJECT}_ik-server_1" 2>&1 || true)
echo "---- IK server log (DDS weights) ----"
grep -E "poise-ik-server|weights" <<< "$ik_log" | tail -5 || true
taken=$(grep -c "taken from the DDS weights topic" <<< "$ik_log" || true)
rejected=$(grep -c "rejected weights" <<< "$ik_log" || true)
echo "ik-server: weights installed from DDS $taken, rejected $rejected"
docker-compose -f "$COMPOSE_FILE" -p "$PROJECT" ps
for s in replay learner ik-server; do podman logs "${PROJECT}_${s}_1" > "$WORK/$s.log" 2>&1 || true; done
for i in $(seq 1 "$ACTORS"); do podman logs "${PROJECT}_actor_$i" > "$WORK/actor_$i.log" 2>&1 || true; done
[ "$training_ok" = 1 ] || die "within $CHECK_S s: not every actor's inserts, learner updates and actor weights versions > 0 (figures above; logs in $WORK)"
grep -q "^REACHED" <<< "$(grep -v '^(' <<< "$ik_out")" || die "the IK query did not answer REACHED"
[ "$rejected" = 0 ] || die "the IK server rejected the learner's weights (log above)"
[ "$taken" -ge 1 ] || die "the IK server took no weights from the learner (log above)"
say "PASS: image build ${build_s} s, checks ${check_s} s"
