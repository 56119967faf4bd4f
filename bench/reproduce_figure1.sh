#!/usr/bin/env bash
# Reproduce the paper's Figure 1 (right): fully observable set, 800 scenes x 20
# demonstrations, 32x32, Conv-Deconv-Linear, K = 100..4000, 30 LEARCH iterations,
# and the single-step baseline. Resumable: run it again after an interruption.
#
# Usage: bench/reproduce_figure1.sh [OUT]    (default OUT: results/figure1)
# Extra settings for `deep-learch train` can be passed in TRAIN_ARGS.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results/figure1}
BIN=${BIN:-.venv/bin/deep-learch}
WIDTH=${WIDTH:-16}
mkdir -p "$OUT"
if [ ! -f "$OUT/fully_observable.npz" ]; then
  "$BIN" generate --dataset fully_observable --scenes 800 --demos 20 --size 32 --seed 0 \
      --out "$OUT/fully_observable.npz"
fi
RESUME=()
if ls "$OUT"/*/checkpoint.pt >/dev/null 2>&1; then RESUME=(--resume); fi
# shellcheck disable=SC2086
"$BIN" train --data "$OUT/fully_observable.npz" --model conv_deconv_linear \
    --inner-steps 100,500,1000,2000,4000 --iterations 30 --baseline single_step \
    --width "$WIDTH" --out "$OUT" "${RESUME[@]}" ${TRAIN_ARGS:-}
