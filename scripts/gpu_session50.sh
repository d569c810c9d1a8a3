#!/usr/bin/env bash
# Session 33, second device script: the CUDA run of the droplet's CI band with the case's
# session-33 curvature ("tangent", -1.9% +- 3 points at 40 across on the CPU), and the parity
# tests of the curvature forms ("tangent" included). Output: $OUT/log-50.txt and the two test logs.
set -u -o pipefail
LOG=log-50.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee -a "$L"
timeout 150 .gpu/droplet --test-threads 2 --nocapture lamb > "$OUT/test-droplet.txt" 2>&1
say "droplet CI test rc $?: $(grep -E '^test result' "$OUT/test-droplet.txt" | tail -1)"
grep -E "droplet 40|linear drop|relaxing offset|panicked" "$OUT/test-droplet.txt" | cut -c1-400 | head -12 | tee -a "$L"
timeout 90 .gpu/parity --test-threads 1 --nocapture droplet > "$OUT/test-parity.txt" 2>&1
say "parity (droplet) rc $?: $(grep -E '^test result' "$OUT/test-parity.txt" | tail -1)"
grep -E "parity after|FAILED|panicked" "$OUT/test-parity.txt" | cut -c1-400 | head -12 | tee -a "$L"
say "done"
