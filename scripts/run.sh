#!/usr/bin/env bash
# The main job: installs what is missing, builds, then prints the default robot's summary and runs
# one environment episode with a random policy.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
./build/bin/poise robot --robot models/poise_humanoid.yaml
./build/bin/poise episode --robot models/poise_humanoid.yaml --seed 1
