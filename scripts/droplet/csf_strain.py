"""The CSF force's mode-2 stiffness on a strained lattice drop (the drop's first swing).

The oscillating drop's particles move far less than a spacing (D ~ 0.016: 0.1 dr at 80 across,
0.45 dr at 320), so during a swing the lattice is strained rather than re-sampled. This script
strains the whole lattice start by x' = c + (x - c) diag(1 + e, 1 / (1 + e)), which turns the
drop into an ellipse r ~ R (1 + e cos 2 theta) whose particles keep their lattice neighbours,
and prints, per curvature form, the cos 2 theta moment of the radial CSF force antisymmetrised
in e over its analytic 4 e sigma (1 = right) and the mean force per unit angle over sigma
("stiffness/mean"), with the CPU backend's operators in float64 (as csf_ellipse.py, which
re-samples the ellipse on the lattice instead). "exact" uses kappa = (1 + 3 e cos 2 theta) / R.
Usage: PYTHONPATH=/tmp/pylib python3 csf_strain.py E RES ...
"""
import sys
import numpy as np
from static_csf import kernels, pairs
from csf_decompose import depth_of
def moments(res, e, R0=0.1875, rhog=0.001):
    dr=1/res; h=2*dr
    g=(np.arange(res)+0.5)*dr; X,Y=np.meshgrid(g,g,indexing='ij'); x0=np.c_[X.ravel(),Y.ravel()]
    ph=(np.hypot(x0[:,0]-0.5,x0[:,1]-0.5)<R0).astype(int)
    x=0.5+(x0-0.5)*np.array([1+e,1/(1+e)])
    th=np.arctan2(x[:,1]-0.5,x[:,0]-0.5)
    W,F=kernels(h); i,j,r=pairs(x,h); d=np.linalg.norm(r,axis=1); N=len(x)
    sig=np.bincount(i,W(d),N); rho=np.where(ph==1,1.0,rhog)/np.median(sig)*sig; V=1/sig; f=F(d)
    other=ph[i]!=ph[j]
    w=(V[i]**2+V[j]**2)*np.where(other,rho[i]/(rho[i]+rho[j]),0)*f
    gc=np.c_[np.bincount(i,w*r[:,0],N),np.bincount(i,w*r[:,1],N)]*sig[:,None]
    wg=(V[i]**2+V[j]**2)*np.where(other,0.5,0)*f
    gn=np.c_[np.bincount(i,wg*r[:,0],N),np.bincount(i,wg*r[:,1],N)]*sig[:,None]
    mag=np.linalg.norm(gn,axis=1); rel=mag>0.01/h
    n=np.zeros_like(gn); n[rel]=gn[rel]/mag[rel,None]
    ok=rel[i]&rel[j]; phi=np.where(other,-1.0,1.0); fv=f*V[j]
    dot=((n[i]-phi[:,None]*n[j])*r).sum(1)
    num=np.bincount(i,np.where(ok,dot*fv,0),N); den=np.bincount(i,np.where(ok,d*d*fv,0),N)
    rn=(r*n[i]).sum(1); dent=np.bincount(i,np.where(ok,(d*d-rn*rn)*fv,0),N)
    kA=np.where(rel&(den!=0),2*num/np.where(den==0,1,den),0)
    kT=np.where(rel&(dent!=0),num/np.where(dent==0,1,dent),0)
    wv=W(d)*V[j]; share=np.bincount(i,np.where(other,wv,0),N)/np.bincount(i,wv,N); dep=h*depth_of(share)
    def inter(k):
        q=1+dep*k; return np.where((k!=0)&(q>0.25),k/np.where(q>0.25,q,1),k)
    def mean(k):
        has=k!=0; wm=wv*has[j]*np.where(other,-1.0,1.0)
        return np.where(has,np.bincount(i,wm*k[j],N)/np.maximum(np.bincount(i,wv*has[j],N),1e-300),0)
    kI=inter(kA)
    ks={'particle':kA,'interface':kI,'interface_mean':mean(kI),'tangent':kT,'tangent_mean':mean(kT)}
    drop=ph==1; gr=(V[:,None]*gc*np.c_[np.cos(th),np.sin(th)]).sum(1); c2=np.cos(2*th)
    ks['exact']=np.where(kA!=0,(1+3*e*c2)/R0*np.where(ph==1,1,-1),0)
    return {k:((v*gr)[drop].sum()/(2*np.pi),((v*gr)*c2)[drop].sum()/np.pi) for k,v in ks.items()}
if __name__ == '__main__':
    e = float(sys.argv[1])
    print('resolution,strain,variant,stiffness,mean_force')
    for res in [int(a) for a in sys.argv[2:]]:
        p = moments(res, e); m = moments(res, -e)
        for k in p:
            print(f"{res},{e},{k},{(p[k][1]-m[k][1])/2/(4*e):.4f},{(p[k][0]+m[k][0])/2:.4f}", flush=True)
