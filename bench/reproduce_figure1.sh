#!/usr/bin/env bash
# Reproduce the paper's Figure 1 (right): 800 scenes x 20 demonstrations at 32x32,
# K = 100..4000 inner steps, 30 LEARCH iterations, and the single-step baseline.
# Resumable: run it again after an interruption.
#
# Usage: bench/reproduce_figure1.sh [OUT]    (default OUT: results/figure1)
# Environment:
#   DATASET   fully_observable (default) | lidar | moving_object
#   SETTINGS  package (default: this package's defaults) | paper (--paper-settings)
#   SEEDS     seeds to run, e.g. "0 1 2" (default "0"): each seed draws its own data
#             set, split and initialisation; runs go to OUT/<dataset>/<settings>/seed<S>
#   KS        inner steps, comma-separated (default 100,500,1000,2000,4000)
#   WIDTH     channels per layer (default: the settings' own)
#   JOBS      runs trained at once, each in its own process (default 1); 2 uses both
#             cores of this machine with one thread a run (`deep-learch train --jobs`)
#   COMPILE   1 (default): `--compile` (torch.compile the projection); 0: eager
#   TRAIN_ARGS  extra `deep-learch train` flags
#   SCENES, DEMOS, SIZE, ITERATIONS  the data set and the run (default 800, 20, 32, 30;
#             smaller for a quick check of the script)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results/figure1}
BIN=${BIN:-.venv/bin/deep-learch}
DATASET=${DATASET:-fully_observable}
SETTINGS=${SETTINGS:-package}
SEEDS=${SEEDS:-0}
KS=${KS:-100,500,1000,2000,4000}
SCENES=${SCENES:-800}
DEMOS=${DEMOS:-20}
SIZE=${SIZE:-32}
ITERATIONS=${ITERATIONS:-30}
EXTRA=()
if [ "$SETTINGS" = paper ]; then EXTRA+=(--paper-settings); fi
if [ -n "${WIDTH:-}" ]; then EXTRA+=(--width "$WIDTH"); fi
if [ "${COMPILE:-1}" = 1 ]; then EXTRA+=(--compile); fi
for SEED in $SEEDS; do
  DIR="$OUT/$DATASET/$SETTINGS/seed$SEED"
  mkdir -p "$DIR"
  DATA="$OUT/$DATASET/data_seed$SEED.npz"
  if [ ! -f "$DATA" ]; then
    "$BIN" generate --dataset "$DATASET" --scenes "$SCENES" --demos "$DEMOS" --size "$SIZE" \
        --seed "$SEED" --out "$DATA"
  fi
  RESUME=()
  if ls "$DIR"/*/checkpoint.pt >/dev/null 2>&1; then RESUME=(--resume); fi
  # shellcheck disable=SC2086
  "$BIN" train --data "$DATA" --inner-steps "$KS" --iterations "$ITERATIONS" --baseline single_step \
      --seed "$SEED" --out "$DIR" --jobs "${JOBS:-1}" "${EXTRA[@]}" "${RESUME[@]}" ${TRAIN_ARGS:-}
done
