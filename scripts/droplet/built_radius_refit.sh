#!/usr/bin/env bash
# Session 32: refit the recorded Laplace-start histories (CPU, sigma 1, interface curvature) against
# the drop as built (droplet::drop_radius) and join the verdicts with the ones against the nominal
# radius that the runs reported. Writes docs/results/droplet-built-radius-refit-cpu.csv.
# Usage: bash scripts/droplet/built_radius_refit.sh [path/to/sphgpu]
set -eu
S=${1:-target/release/sphgpu}
R=docs/results
T=$(mktemp -d)
echo "resolution,drop_particles,radius_over_R,lamb_factor,rel_error_linear_nominal,rel_error_linear,window_spread_linear,time_scale,viscosity_factor,amplitude_linear,history_error" > "$T/out.csv"
for n in 40 60 80 100 120; do
  tag=$n-p3-interface-cpu; [ $n = 40 ] && tag=40-ci-interface-cpu
  $S validate droplet --refit "$R/droplet-laplace-history-$tag.csv" --resolution $n --sigma 1 --out "$T/$n" > "$T/$n.txt"
  python3 - "$n" "$R/droplet-laplace-$tag.csv" "$T/$n/droplet_refit_linear.csv" "$T/$n.txt" >> "$T/out.csv" <<'PY'
import csv, math, re, sys
n = int(sys.argv[1])
old = next(csv.DictReader(open(sys.argv[2])))
new = next(csv.DictReader(open(sys.argv[3])))
# R_eff / R as the refit printed it (droplet::drop_radius) and the drop particles it stands for
ratio = float(re.search(r"the drop as built: radius [0-9.]+ m = ([0-9.]+) R", open(sys.argv[4]).read()).group(1))
cnt = round(math.pi * (ratio * 0.1875 * n) ** 2)
ratio = math.sqrt(cnt / math.pi) / n / 0.1875  # exact again from the whole count
print(",".join([str(n), str(cnt), "%.5f" % ratio, "%.5f" % ratio**1.5, old["rel_error_linear"], new["err_0"], new["spread"],
                new["time_scale"], new["viscosity_factor"], new["amplitude"], new["history_error"]]))
PY
done
cp "$T/out.csv" "$R/droplet-built-radius-refit-cpu.csv"
column -s, -t "$R/droplet-built-radius-refit-cpu.csv"
rm -rf "$T"
