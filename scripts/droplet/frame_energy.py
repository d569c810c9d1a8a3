#!/usr/bin/env python3
# Kinetic energy of a droplet frame (sphgpu .vtu, 2D, the unit box of cases/droplet.toml): drop and
# gas, the drop's outer band (3 dr), the largest speeds and the mode-2 surface velocity
# 2 <u_r cos 2 theta> over that band. Usage: frame_energy.py FRAME.vtu ... (session 29: the frames
# of scripts/gpu_session41.sh at 0.6 / 0.8 / 1.0 T_Lamb, 320 across; docs/validation.md).
import numpy as np, sys, os
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from frame_modes import read  # the .vtu reader
# masses taken as rho dr^2 (the solver calibrates them to the lattice sum, within ~0.1% of that)
for f in sys.argv[1:]:
    d=read(f); p=d['pos']; v=d['velocity']; ph=d['phase']; rho=d['density']
    N=int(round(np.sqrt(len(ph)))); dr=1.0/N
    m_d=1.0*dr*dr; m_g=0.001*dr*dr  # mass per particle ~ rho dr^2 (per unit depth)
    x=p[:,0]-0.5; y=p[:,1]-0.5; r=np.hypot(x,y); th=np.arctan2(y,x)
    sp2=(v[:,0]**2+v[:,1]**2)
    drop=ph==1; gas=~drop
    R=0.1875
    ke_d=0.5*m_d*sp2[drop].sum(); ke_g=0.5*m_g*sp2[gas].sum()
    band=drop&(r>R-3*dr)
    ke_band=0.5*m_d*sp2[band].sum()
    ur=(v[:,0]*x+v[:,1]*y)/np.maximum(r,1e-12)
    # mode-2 surface velocity from the drop's outer band: mean of ur*cos2theta*2
    a2=2*np.mean(ur[band]*np.cos(2*th[band]))
    print(f.split('/')[-1],'N',N,'KE drop %.2e gas %.2e band(3dr) %.2e'%(ke_d,ke_g,ke_band),'max|v| drop %.3f gas %.3f'%(np.sqrt(sp2[drop].max()),np.sqrt(sp2[gas].max())),'mode-2 u_r at surface %.4f m/s'%a2,
          'rms u_r band %.4f'%np.sqrt(np.mean(ur[band]**2)))
