#!/usr/bin/env bash
# The main job: installs what is missing, builds, prints the default robot's summary, runs one
# environment episode with a random policy, and evaluates the shipped policy (paper Table I measure).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
./build/bin/poise robot --robot models/poise_humanoid.yaml
./build/bin/poise episode --robot models/poise_humanoid.yaml --seed 1
./build/bin/poise eval --policy models/poise_fast_policy.bin --trials 300 --seed 7
