#!/usr/bin/env bash
# The next device call for the Re 10000 steady state at 512^2 (BUDGET s, default 585): resume the
# grid-sequenced 512^2 run (started by session 27 from the 256^2 steady state at 700.9 L/U,
# `validate --init-from`) from its checkpoint at 844.0 L/U, which is committed as
# docs/results/restart/re10k-seq-512-pt100-t844.tar.xz (device files do not outlast a session,
# so the restart point travels in git), with stops every 100 L/U until the steady-state test
# stops it. The energy fit of docs/validation.md (an estimate) puts that stop near 880-1010 L/U,
# 40-170 L/U on, 2-8 minutes at the 2.9 s per L/U measured on an H100. A second call on the same
# warm machine carries on from the checkpoint the first left in /tmp; a call on a fresh machine
# after one that ran should carry the unpacked folder from its tgz in .gpu/ (it is later than the
# committed one). Binaries: .gpu/sphgpu from scripts/gpu_stage.sh (or just cargo build --release
# and copy target/release/sphgpu there), carried with carry [".gpu"].
# Session 28 ran it (H100, one call): the steady-state test stopped the run at 898.5 L/U with
# RMS u / v 0.0117 / 0.0115 (docs/validation.md); the memory test passed on the GPU.
set -u -o pipefail
START=$(date +%s) # (gpu_env.sh, sourced below, sets its own T0)
N=re10k-seq-512-pt100
TAR=docs/results/restart/$N-t844.tar.xz
if [ ! -f ".gpu/$N/checkpoint.bin" ]; then
  mkdir -p .gpu
  tar xJf "$TAR" -C .gpu 2>/dev/null ||
    python3 -c "import tarfile,sys; tarfile.open(sys.argv[1]).extractall(sys.argv[2])" "$TAR" .gpu ||
    { echo "cannot unpack $TAR"; exit 1; }
fi
# first, seconds: the GPU half of the summary's memory figures, new in session 27 and not yet run
# on a GPU (the test executable from scripts/gpu_stage.sh, when staged)
LOG=log-37.txt . "$(dirname "$0")/gpu_env.sh" # NVRTC_DIR found once, for gpu_session31.sh too
if [ -x .gpu/checkpoint ]; then
  .gpu/checkpoint --test-threads 1 the_summary_gives_the_allocated_bytes 2>&1 | grep -E "^test |test result" | tee -a "$L"
fi
RES=512 TAG=seq STOPS="${STOPS:-900 1000 1100 1200 1300}" BUDGET=$(( ${BUDGET:-585} - ($(date +%s) - START) )) \
  bash "$(dirname "$0")/gpu_session31.sh" 2>&1 | grep -v "^-\|^d\|^total"
