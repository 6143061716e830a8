#!/usr/bin/env bash
# deploy/docker-compose.yml (or the file given) is a valid compose file for Debian's
# docker-compose 1.29, which checks it against its bundled Compose Specification schema. On
# failure, prints docker-compose's reason and the services and top-level keys the file declares.
# docker-compose comes from scripts/setup.sh.
# usage: tests/test_compose.sh [COMPOSE_FILE]
set -uo pipefail
cd "$(dirname "$0")/.."
file=${1:-deploy/docker-compose.yml}
if ! command -v docker-compose > /dev/null; then
  echo "test_compose: docker-compose not found; install it with scripts/setup.sh (Debian package docker-compose)" >&2
  exit 1
fi
if docker-compose -f "$file" config -q; then
  echo "test_compose: $file is valid for docker-compose $(docker-compose version --short 2>/dev/null);" \
       "services: $(docker-compose -f "$file" config --services | tr '\n' ' ')"
  exit 0
fi
echo "test_compose: $file is invalid (above: docker-compose's reason); what it declares:" >&2
/usr/bin/python3 - "$file" >&2 <<'PY' || true
import sys, yaml
doc = yaml.safe_load(open(sys.argv[1])) or {}
print("  top-level keys:", ", ".join(map(str, doc)))
for name, svc in (doc.get("services") or {}).items():
    print(f"  service {name}: " + ", ".join(f"{k}={v!r}" for k, v in (svc or {}).items() if k in ("image", "command", "network_mode", "deploy")))
PY
exit 1
