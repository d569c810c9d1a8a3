#!/usr/bin/env bash
# Session 29: the droplet histories committed under docs/results refitted against the linearised
# initial-value solution of the same drop and start (`sphgpu validate droplet --refit`, which
# computes it; docs/validation.md, "Against linear theory's whole history"). CPU only, ~1 minute.
# Writes docs/results/droplet-linear-clock-{issue-case,conditioned}.csv, the references
# droplet-linear-reference-{issue,conditioned}.csv with their damped-sine refits
# droplet-linear-reference-refit-{issue,conditioned}.csv and droplet-linear-clock-320-variants.csv
# (the charts are drawn by `sphgpu docs` from these).
set -eu
S=${S:-./target/release/sphgpu}
R=docs/results
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
COND=(--ca 0.04875 --ca2-over-we 0.0034375)
# histories under short names: NAME=FILE
refit() { # OUT_CSV EXTRA_ARGS... -- NAME=FILE...
  local out=$1; shift
  local args=()
  while [ "$1" != "--" ]; do args+=("$1"); shift; done; shift
  rm -rf "$W/h" "$W/o"; mkdir -p "$W/h"
  local refits=()
  for nf in "$@"; do cp "$R/${nf#*=}" "$W/h/${nf%%=*}.csv"; refits+=(--refit "$W/h/${nf%%=*}.csv"); done
  "$S" validate droplet "${refits[@]}" "${args[@]}" --out "$W/o" | sed -n '/the fitted linear drop/,$p'
  cp "$W/o/droplet_refit_linear.csv" "$R/$out"
}
# the reference itself, from the shortest run that writes it (24 across, 3 periods, ~20 s)
reference() { # TAG EXTRA_ARGS...
  local tag=$1; shift
  "$S" validate droplet --backend cpu --resolution 24 --periods 3 --sigma 1 -q "$@" --out "$W/ref-$tag" >/dev/null || true
  cp "$W/ref-$tag/droplet_reference_sigma1.csv" "$R/droplet-linear-reference-$tag.csv"
  rm -rf "$W/o"
  "$S" validate droplet --refit "$R/droplet-linear-reference-$tag.csv" "$@" --out "$W/o" >/dev/null
  cp "$W/o/droplet_refit.csv" "$R/droplet-linear-reference-refit-$tag.csv"
}
reference issue
reference conditioned "${COND[@]}"
refit droplet-linear-clock-issue-case.csv -- \
  40-cpu=droplet-history-40-cpu.csv 60-cpu=droplet-history-60-cpu.csv 80-cpu=droplet-history-80-cpu.csv \
  80-cuda-h200=droplet-history-80-cuda-h200.csv 100-cuda-h200=droplet-history-100-cuda-h200.csv \
  120-cuda-h200=droplet-history-120-cuda-h200.csv 160-cuda-h200=droplet-history-160-cuda-h200.csv \
  interface-160-cuda-h100=droplet-interface-history-160-cuda-h100.csv \
  interface-240-cuda-h100=droplet-interface-history-240-cuda-h100.csv \
  interface-160-p3-cuda-h100=droplet-interface-history-160-p3-cuda-h100.csv \
  interface-240-p3-cuda-h100=droplet-interface-history-240-p3-cuda-h100.csv \
  interface-320-p3-cuda-h100=droplet-interface-history-320-p3-cuda-h100.csv \
  interface-480-p3-cuda-h100=droplet-interface-history-480-p3-cuda-h100.csv
refit droplet-linear-clock-conditioned.csv "${COND[@]}" -- \
  interface-40-cpu=droplet-conditioning-interface-history-40-cpu.csv \
  interface-60-cpu=droplet-conditioning-interface-history-60-cpu.csv \
  interface-80-cpu=droplet-conditioning-interface-history-80-cpu.csv \
  interface-100-cpu=droplet-conditioning-interface-history-100-cpu.csv \
  interface-120-cpu=droplet-conditioning-interface-history-120-cpu.csv \
  interface-160-cpu=droplet-conditioning-interface-history-160-cpu.csv \
  interface-80-cuda-h100=droplet-conditioning-interface-history-80-cuda-h100.csv \
  interface-120-cuda-h100=droplet-conditioning-interface-history-120-cuda-h100.csv \
  interface-160-cuda-h100=droplet-conditioning-interface-history-160-cuda-h100.csv \
  interface-200-cuda-h100=droplet-conditioning-interface-history-200-cuda-h100.csv \
  interface-240-cuda-h100=droplet-conditioning-interface-history-240-cuda-h100.csv \
  interface-320-cuda-h200=droplet-conditioning-interface-history-320-cuda-h200.csv
# the 320-across variants of session 29's device calls 2 and 3 (the issue's case; h/dr and the
# sound speed do not enter linear theory, so one reference serves them all)
refit droplet-linear-clock-320-variants.csv -- \
  interface=droplet-interface-history-320-p3-cuda-h100.csv \
  interface-rerun=droplet-interface-history-320-rerun-cuda-h100.csv \
  interface-cfl0.125=droplet-interface-history-320-cfl0.125-cuda-h100.csv \
  interface-pb10=droplet-interface-history-320-pb10-cuda-h100.csv \
  particle=droplet-particle-history-320-cuda-h100.csv \
  interface-laplacian=droplet-interface-history-320-laplacian-cuda-h100.csv \
  interface-c0.5=droplet-interface-history-320-c0.5-cuda-h100.csv \
  interface-h2.5=droplet-interface-history-320-h2.5-cuda-h100.csv
