#!/usr/bin/env bash
# Session 28's device calls 2-6 (BUDGET s, default 560): the GPU test suite after the restore
# fix (a restored backend now builds its cell grid and, with the summation density, its density,
# so the diagnostics row a resumed run writes at its checkpoint time reports that state; it had
# 0 neighbours and the initial lattice's density), and that row end to end on the CUDA backend:
# a 128^2 run interrupted between two outputs by SIGINT, resumed, and the rows around the resume
# printed. TESTS: the test executables to run (default all staged). Binaries and test
# executables from scripts/gpu_stage.sh in .gpu/. The first call (H100) found two failures,
# mended before the second: the restore's density pass left at once (a zero-length step of a run
# under way), and the slab-exchange parity test compared the GPU's reloaded particles in their
# order, which a restore now sorts.
set -u -o pipefail
LOG=log-38.txt . "$(dirname "$0")/gpu_env.sh"
nvidia-smi --query-gpu=name,clocks.max.sm,memory.total --format=csv,noheader | tee -a "$L"
for t in ${TESTS:-checkpoint parity params_layout grid analytic watchdog three_d cavity3d dambreak cavity droplet}; do
  [ -x ".gpu/$t" ] || { say "$t: not staged"; continue; }
  [ "$(left)" -lt 60 ] && { say "stop before $t: $(left) s left"; break; }
  timeout 150 ".gpu/$t" --test-threads 2 > "/tmp/test-$t.txt" 2>&1
  say "$t rc $?: $(grep -E '^test result' "/tmp/test-$t.txt" | tail -1)"
  grep -E -A3 "FAILED|panicked" "/tmp/test-$t.txt" | cut -c1-600 | head -24 | tee -a "$L"
  grep -E "^test .*(cuda|gpu)" "/tmp/test-$t.txt" | head -40 >> "$L"
done
if [ -x .gpu/mpi ] && [ "$(left)" -gt 90 ]; then
  SPHGPU_EXE=.gpu/sphgpu-mpi SPHGPU_MPI_TEST_BACKEND=cuda timeout 150 .gpu/mpi --test-threads 1 2>&1 \
    | grep -E "test result|panicked|FAILED" | head -10 | sed "s/^/mpi-cuda /" | tee -a "$L"
fi
say "== the resumed row end to end: 128^2 Re 100 on CUDA (outputs every 1 s), SIGINT at 4 s, resumed to 2 s past the checkpoint"
R="run --backend cuda -q --set particles.resolution=128 --set output.vtk=false --set output.interval=1 --out /tmp/rs"
rm -rf /tmp/rs
TC=$(timeout -s INT 4 $S $R --t-end 100 2>&1 | tee -a "$L" | grep -o "interrupted at t = [0-9.]*" | grep -o "[0-9.]*$")
say "checkpoint at t = $TC s"
$S run --resume /tmp/rs -q --t-end "$(python3 -c "import math; print(math.ceil(${TC:-0}) + 2)")" 2>&1 | tail -2 | tee -a "$L"
python3 - /tmp/rs "$L" <<'PY'
import csv, json, sys
d = sys.argv[1]
rows = list(csv.DictReader(open(d + "/diagnostics.csv")))
t_res = [float(r["t"]) for r in rows]
bad = [r for r in rows[1:] if int(r["min_neighbours"]) == 0 or float(r["max_density_dev"]) < 1e-5]
off = [r for r in rows if abs(float(r["t"]) - round(float(r["t"]))) > 1e-6]
out = [f"rows {len(rows)}, t {t_res[0]} .. {t_res[-1]}; rows off the output times (the resume): {len(off)}; rows after t = 0 with 0 neighbours or a lattice density: {len(bad)}"]
for r in off:
    i = rows.index(r)
    for x in rows[max(0, i - 1): i + 2]:
        out.append("  t %s step %s max_density_dev %s mean %s neighbours %s-%s" % (x["t"], x["step"], x["max_density_dev"], x["mean_density_dev"], x["min_neighbours"], x["max_neighbours"]))
print("\n".join(out))
open(sys.argv[2], "a").write("\n".join(out) + "\n")
PY
say "done"
