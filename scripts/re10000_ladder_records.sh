#!/usr/bin/env bash
# Copies the records of a Re 10000 ladder run (sphgpu validate cavity-re10000 --ladder N
# --variant pb1: --variant pt100:..., as scripts/gpu_session30.sh and the CPU command in
# docs/validation.md run it) into docs/results: per rung and variant the validation record
# cavity-re10000-N-LABEL-BACKEND.json and its kinetic-energy history every 1 L/U,
# cavity-re10000-N-LABEL-BACKEND-energy.csv (t, kinetic_energy, max_density_dev, min_neighbours).
# Then it rebuilds docs/results/cavity-re10000-ladder.csv, the table and chart of
# docs/validation.md, from every such record (the 512^2 pb1 row is the 170 L/U run,
# cavity-re10000-t170-cuda.json, unless a cavity-re10000-512-pb1-*.json exists).
# Usage: scripts/re10000_ladder_records.sh [LADDER_OUT_DIR ...]
set -eu
for D in "$@"; do
for r in "$D"/n*_*; do
  [ -f "$r/validation.json" ] || { echo "skip $r: no validation.json"; continue; }
  b=$(basename "$r")             # n64_cpu_pb1, n128_cuda_pt100
  n=${b%%_*}; n=${n#n}; rest=${b#*_}; be=${rest%%_*}; label=${rest#*_}
  stem=docs/results/cavity-re10000-$n-$label-$be
  # a record mended by hand carries a "note" (how); the run folder's own record would undo it
  if [ -f "$stem.json" ] && grep -q '"note"' "$stem.json"; then
    echo "skip $r: $stem.json has a note (mended by hand); remove it first to replace it"; continue
  fi
  cp "$r/validation.json" "$stem.json"
  python3 "$(dirname "$0")/energy_history.py" "$r/diagnostics.csv" "$stem-energy.csv"
  echo "$stem.json"
done
done
python3 - <<'PY'
import glob, json, os, re
rows = []
for f in sorted(glob.glob("docs/results/cavity-re10000-*-*-*.json")):
    m = re.fullmatch(r"cavity-re10000-(\d+)-([a-z0-9]+)-(cpu|cuda)\.json", os.path.basename(f))
    if m:
        rows.append((int(m[1]), m[2], m[3], f))
if not any(r[0] == 512 and r[1] == "pb1" for r in rows):
    rows.append((512, "pb1", "cuda", "docs/results/cavity-re10000-t170-cuda.json"))
rows.sort(key=lambda r: (r[1], r[0]))
with open("docs/results/cavity-re10000-ladder.csv", "w") as out:
    out.write("resolution,variant,rms_u,rms_v,max_u,max_v,t_end,steps,wall_s,device,record\n")
    for n, label, be, f in rows:
        d = json.load(open(f))
        e = d["errors"]
        out.write(f"{n},{label},{e['rms_u']:.8f},{e['rms_v']:.8f},{e['max_u']:.8f},{e['max_v']:.8f},"
                  f"{d['t_end']:g},{d['steps']},{d['wall_seconds']:.1f},\"{d['backend']['device']}\",{os.path.basename(f)}\n")
print(open("docs/results/cavity-re10000-ladder.csv").read())
PY
