# Sourced by the scripts/gpu_session*.sh scripts on the GPU machine: output folder, NVRTC and
# CUDA libraries, the GPU-test switches, the staged binary, a timestamped logger and a run summary.
# Callers may set LOG (file name under $OUT, default log.txt) before sourcing.
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"/v
# (searched once: a script that sources this and then runs another that does passes it on)
NVRTC_DIR=${NVRTC_DIR:-$(dirname "$(find / -name 'libnvrtc.so*' -not -path '*/proc/*' 2>/dev/null | head -1)")}
export NVRTC_DIR
export LD_LIBRARY_PATH="$NVRTC_DIR:/usr/local/cuda/lib64:${LD_LIBRARY_PATH:-}"
export SPHGPU_REQUIRE_GPU=1 SPHGPU_REQUIRE_NVRTC=1 SPHGPU_EXE=.gpu/sphgpu
S=.gpu/sphgpu
L="$OUT/${LOG:-log.txt}"
T0=$(date +%s)
say() { echo "[$(( $(date +%s) - T0 ))s] $*" | tee -a "$L"; }
# one line per run folder: backend, particles, steps, ms/step, M particle-steps/s, GPU bytes/particle
# (the buffers by construction, and the driver's figure, which is rounded to 32 MiB below ~1M particles)
# and where the wall time went (summary.json's wall_split, since session 13)
summ() { python3 -c "import json,sys;d=json.load(open(sys.argv[1]+'/summary.json'));print(sys.argv[2],d['backend']['kind'],'N',d['particles'],'steps',d['steps'],'ms/step %.4f'%d['ms_per_step'],'Mps %.1f'%(d['particle_steps_per_second']/1e6),'B/p %.1f (driver %.1f)'%(d.get('memory_allocated_bytes',d['memory_bytes'])/d['particles'],d['memory_bytes']/d['particles']),*(['wall: stepping %.2f checks %.2f outputs %.2f s'%tuple(d['wall_split'][k] for k in ('advance_s','checks_s','outputs_s'))] if 'wall_split' in d else []))" "$1" "$2"; }
# one line per mpi-run folder: ranks, particles, steps, ms/step, and per rank compute, exchange and halo
msumm() { python3 -c "
import json,sys
d=json.load(open(sys.argv[1]+'/summary.json'))
r=d.get('per_rank',[])
print(sys.argv[2],'ranks',d.get('ranks',1),'N',d.get('particles_final',d.get('particles')),'steps',d['steps'],'ms/step %.3f'%d['ms_per_step'],
 'compute',' '.join('%.3f'%x['compute_ms_per_step'] for x in r),'exch',' '.join('%.3f'%x['exchange_ms_per_step'] for x in r),
 'halo',' '.join('%.0f'%x['halo_particles_mean'] for x in r))" "$1" "$2"; }
# where a run's wall time went, from diagnostics.csv's wall_s column: seconds per output interval
# over the first and last tenth of the outputs, the median, and ms per step at the start and end
wall_split() { python3 -c "
import csv,sys,statistics as st
r=list(csv.DictReader(open(sys.argv[1])))
w=[float(x['wall_s']) for x in r]; s=[int(x['step']) for x in r]
d=[w[i+1]-w[i] for i in range(len(w)-1)]; n=[s[i+1]-s[i] for i in range(len(s)-1)]
k=max(1,len(d)//10)
ms=lambda a,b: 1e3*sum(d[a:b])/max(1,sum(n[a:b]))
print(sys.argv[2],'wall per output: first %.3f s, median %.3f s, last %.3f s; ms/step first tenth %.4f, last tenth %.4f, whole %.4f'%(st.mean(d[:k]),st.median(d),st.mean(d[-k:]),ms(0,k),ms(len(d)-k,len(d)),ms(0,len(d))))" "$1" "$2"; }
# the paper's timing case (512^2, dt 2.5e-5, 400,000 steps) run as a validation, once per
# argument "TAG:KEY=VALUE KEY=VALUE ..." (its --set overrides; a word starting with -- such as
# --fast-math is passed as it is): the table and a run summary in the log, and
# paper-case-TAG.json and paper-case-TAG-diagnostics.csv in OUT/paper-cases.tgz (re-packed after
# each variant, since at most 8 files come back from OUT)
paper_case_variants() {
  local V="cavity-re100 --backend cuda --block-size 128 -q --set particles.resolution=512 --set time.dt=2.5e-5 --set time.steady_tol=0 --set output.vtk=false"
  local v tag sets kv
  for v in "$@"; do
    tag=${v%%:*}; sets=""
    for kv in ${v#*:}; do case $kv in --*) sets="$sets $kv" ;; *) sets="$sets --set $kv" ;; esac; done
    say "== the paper's timing case as a validation: $tag ($sets)"
    rm -rf /tmp/pv
    $S validate $V $sets --out /tmp/pv 2>&1 | tail -3 | tee -a "$L"
    mkdir -p /tmp/paper-cases
    cp /tmp/pv/validation.json "/tmp/paper-cases/paper-case-$tag.json" 2>/dev/null
    cp /tmp/pv/diagnostics.csv "/tmp/paper-cases/paper-case-$tag-diagnostics.csv" 2>/dev/null
    tar czf "$OUT/paper-cases.tgz" -C /tmp paper-cases
    summ /tmp/pv "validate $tag" 2>/dev/null | tee -a "$L"
    wall_split /tmp/pv/diagnostics.csv "$tag" 2>/dev/null | tee -a "$L"
  done
}
# seconds left of a call's BUDGET (default 560) since T0
left() { echo $(( ${BUDGET:-560} - ($(date +%s) - T0) )); }
# whole NEED "TAG:KEY=VALUE ...": paper_case_variants for one variant when NEED s are left, cut
# off (SIGINT) 10 s before the budget ends
whole() {
  if [ "$(left)" -lt "$1" ]; then say "skip ${2%%:*}: $(left) s left"; return; fi
  timeout -s INT "$(( $(left) - 10 ))" bash -c "$(declare -f paper_case_variants say summ wall_split); S=$S L=$L T0=$T0; paper_case_variants '$2'"
}
