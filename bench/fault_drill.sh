#!/usr/bin/env bash
# Fault drills for docs/reliability.md: runs `poise train` on loopback (domain 9), injects one
# fault, and prints one JSON line with what the summary says was published, received and lost.
#
#   bench/fault_drill.sh FAULT [BIN_DIR]
#   FAULT: none | actor | replay | learner | launcher-term | launcher-kill | resume | corrupt-snapshot
#          | corrupt-checkpoint | foreign-actor | duplicate-id
#   LEASE=S sets dds.lease_duration_s (default: the shipped 60 s); STEPS, KILL_AT_S as named.
# Bounded: every run has --minutes 4 and a `timeout`; it starts what it needs and stops it.
set -uo pipefail
fault=${1:?usage: bench/fault_drill.sh FAULT [BIN_DIR]}
bin=${2:-$(cd "$(dirname "$0")/.." && pwd)/build/bin}
steps=${STEPS:-30000}
kill_at=${KILL_AT_S:-15}
work=$(mktemp -d /tmp/poise_drill_XXXXXX)
run=$work/run
common=(--actors 2 --envs 1 --domain 9 --minutes 4 --set learner.hidden=32,32 --set learner.batch_size=32
        --set train.warmup_steps=256 --out "$run")
[[ -n "${LEASE:-}" ]] && common+=(--set "dds.lease_duration_s=$LEASE")

pid_of() { pgrep -f "$1 .*$run" | head -1; }
train() {  # train STEPS [extra args]: runs in the background, sets $launcher
  local n=$1; shift
  timeout 300 "$bin/poise" train --steps "$n" "${common[@]}" "$@" >> "$work/launcher.log" 2>&1 &
  launcher=$!
}
flip_byte() { python3 - "$1" <<'EOF'
import sys, os
p = sys.argv[1]; n = os.path.getsize(p)
with open(p, 'r+b') as f:
    f.seek(n // 2); b = f.read(1); f.seek(n // 2); f.write(bytes([b[0] ^ 0x5a]))
EOF
}
report() {  # report EXIT_CODE [note]
  python3 - "$run/summary.json" "$fault" "$1" "${2:-}" <<'EOF'
import json, sys, os
path, fault, code, note = sys.argv[1:]
out = {"fault": fault, "exit_code": int(code)}
if note: out["note"] = note
if os.path.exists(path):
    s = json.load(open(path))
    a = s["actors"]
    out.update({"stop_reason": s["stop_reason"], "elapsed_s": round(s["elapsed_s"], 1),
                "published": sum(x["transitions_published"] for x in a), "received": sum(x["transitions_received"] for x in a),
                "lost": sum(x["transitions_lost"] for x in a), "resent": sum(x.get("transitions_resent", 0) for x in a),
                "actor_restarts": sum(x["restarts"] for x in a), "replay_restarts": s["replay"].get("restarts", 0),
                "missing_batches": sum(s["replay"]["missing_batches"].values()),
                "learner_restarts": s["learner"].get("restarts", 0), "lost_updates": s["learner"].get("lost_updates", 0),
                "updates": s["learner"]["updates"], "policy": bool(s["policy_path"]), "error": s["error"][:160]})
else:
    out["summary"] = "none"
print(json.dumps(out))
EOF
}

case "$fault" in
  none)
    train "$steps"; wait "$launcher"; report $? ;;
  actor|replay|learner)
    train "$steps"; sleep "$kill_at"
    target=$(pid_of "poise-$fault"); [[ -n "$target" ]] && kill -9 "$target"
    wait "$launcher"; report $? "kill -9 poise-$fault at ${kill_at} s" ;;
  launcher-term)
    train "$steps"; sleep "$kill_at"; kill -TERM "$launcher"; wait "$launcher"; report $? "SIGTERM to poise train at ${kill_at} s" ;;
  launcher-kill)
    train "$steps"; sleep "$kill_at"; kill -9 "$(pgrep -f "^$bin/poise train .*$run" | head -1)"; wait "$launcher" 2>/dev/null; sleep 12
    left=$(pgrep -fc "$run" || true)
    # No summary: the children's own final stats files say what was published and received.
    counts=$(python3 -c "
import json, glob
pub = sum(json.load(open(p))['published_transitions'] for p in glob.glob('$run/actor*.json'))
r = json.load(open('$run/replay.json')); got = sum(r['per_actor'].values())
print('published %d, received %d, snapshot %s, checkpoint %s' % (pub, got, 'yes' if glob.glob('$run/replay.snap') else 'no',
      'yes' if glob.glob('$run/learner/checkpoint.bin') else 'no'))")
    report 137 "SIGKILL to poise train at ${kill_at} s; children left after 12 s: ${left}; from their stats files: ${counts}" ;;
  resume)
    train 8000; wait "$launcher"; train 8000 --resume; wait "$launcher"; report $? "second launch (--resume) of 8000 steps" ;;
  corrupt-snapshot|corrupt-checkpoint)
    train 4000; wait "$launcher"
    file=$run/replay.snap; [[ $fault == corrupt-checkpoint ]] && file=$run/learner/checkpoint.bin
    before=$(sha256sum < "$file"); flip_byte "$file"; flipped=$(sha256sum < "$file")
    train 4000 --resume; wait "$launcher"; code=$?
    kept=$(ls "$file".bad-* 2>/dev/null | head -1)
    same=no; [[ -n "$kept" && $(sha256sum < "$kept") == "$flipped" ]] && same=yes
    report "$code" "one byte flipped; kept aside: ${kept##*/} (bytes unchanged: $same); original still at the path: $([[ -e $file ]] && echo yes || echo no)" ;;
  foreign-actor|duplicate-id)
    train "$steps"; sleep "$kill_at"
    if [[ $fault == foreign-actor ]]; then
      # Another state layout: a foreign fingerprint for this run's replay.
      timeout 20 "$bin/poise-actor" --id 77 --domain 9 --env-state paper --stats "$work/foreign.json" > "$work/foreign.log" 2>&1
      note=$(python3 -c "import json;j=json.load(open('$work/foreign.json'));print('foreign actor: %d steps in 20 s, %d published, waiting for %s' % (j['steps'], j['published_batches'], j['waiting_for'] or '-'))")
    else
      timeout 20 "$bin/poise-actor" --id 1 --domain 9 --stats "$work/dup.json" > "$work/dup.log" 2>&1
      note="second actor with id 1: exit $? ($(grep -o 'already used by the actor [^;]*' "$work/dup.log" | head -1))"
    fi
    wait "$launcher"; report $? "$note" ;;
  *) echo "unknown fault: $fault" >&2; exit 2 ;;
esac
rm -rf "$work"
