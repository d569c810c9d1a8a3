#!/usr/bin/env bash
# Stage the release binary and the GPU-relevant test executables into .gpu/ (git-ignored) for the
# device machine, then the MPI build (`--features mpi`) as .gpu/sphgpu-mpi and its test as
# .gpu/mpi (they need the GPU machine's OpenMPI, libmpi.so.40). Builds what it stages.
set -eu
rm -rf .gpu && mkdir -p .gpu
exe() { # the test executable of target $1 from cargo's JSON messages on stdin
  python3 -c "
import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get('reason')=='compiler-artifact' and m['target']['name']=='$1' and m.get('executable'):
        print(m['executable'])"
}
cargo build --release --all-targets
cp target/release/sphgpu .gpu/
for t in cavity parity params_layout droplet analytic checkpoint watchdog three_d cavity3d dambreak grid drift; do
  cp "$(cargo test --release --no-run --message-format=json 2>/dev/null | exe $t)" ".gpu/$t"
done
if command -v mpicc >/dev/null; then
  cargo build --release --features mpi
  cp target/release/sphgpu .gpu/sphgpu-mpi
  cp "$(cargo test --release --features mpi --no-run --message-format=json 2>/dev/null | exe mpi)" .gpu/mpi
  cargo build --release # leave the default binary in target/
else
  echo "gpu_stage: no MPI here (mpicc not found): .gpu/sphgpu-mpi and .gpu/mpi not staged" >&2
fi
strip .gpu/*
du -sh .gpu
