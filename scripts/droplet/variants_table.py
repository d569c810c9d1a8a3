#!/usr/bin/env python3
# Join droplet validation runs (droplet_sweep.csv + the history CSV of each) into one table with
# the history's late offset: the mean D over t >= 1.5 T_Lamb (linear theory's is 0.0000).
# Usage: variants_table.py OUT.csv LABEL:SWEEP.csv:HISTORY.csv ...   (standard library only)
# SWEEP.csv may also be a `validate droplet --refit` droplet_refit_linear.csv (its verdict
# columns); a fourth field, LABEL:REFIT.csv:HISTORY.csv:RUN_SWEEP.csv, then names the run's own
# droplet_sweep.csv for its particle counts and wall time.
import csv, sys
rows = []
for arg in sys.argv[2:]:
    label, sweep, hist, *run = arg.split(':')
    s = next(csv.DictReader(open(sweep)))
    if 'err_0' in s:  # a refit's table
        r = next(csv.DictReader(open(run[0]))) if run else {}
        s = {'particles': r.get('particles', ''), 'rel_error_linear': s['err_0'], 'window_spread_linear': s['spread'],
             'time_scale': s['time_scale'], 'viscosity_factor': s['viscosity_factor'],
             'amplitude_linear': s['amplitude'], 'history_error': s['history_error'],
             'gas_inside': r.get('gas_inside', ''), 'drop_outside': r.get('drop_outside', ''), 'wall_s': r.get('wall_s', '')}
    h = [(float(x['t_over_T_lamb']), float(x['deformation'])) for x in csv.DictReader(open(hist))]
    late = [d for t, d in h if t >= 1.5]
    rows.append([label, s['particles'], s['rel_error_linear'], s['window_spread_linear'], s['time_scale'],
                 s['viscosity_factor'], s['amplitude_linear'], s['history_error'], '%.5f' % (sum(late) / len(late)),
                 s['gas_inside'], s['drop_outside'], s['wall_s']])
with open(sys.argv[1], 'w') as f:
    f.write('variant,particles,rel_error_linear,window_spread_linear,time_scale,viscosity_factor,amplitude_linear,history_error,late_offset,gas_inside,drop_outside,wall_s\n')
    for r in rows:
        f.write(','.join(r) + '\n')
