#!/usr/bin/env python3
"""Offline: how well ρ of each pass's last steering gather, extrapolated to the final counts by rho (k_end/k)^b, predicts the final
samples' ρ (issue 6, session 17, steer17). Per pass of renders dumped with COVTRACE_FACTORS=DIR (DIR/img.exr with diagnostic_aovs;
see rounds.py --factors): the Neyman loss (rounds.neyman_loss) of the ρ the pass used, of the raw last gather, of fixed exponents
b (k_end: the counts grown uniformly to the final total, as the render predicts them; ORACLE=1: the final counts) and of the
two-gather slope pooled over (2r+1)^2 windows or whole regions. Usage: python factor_exponents.py DIR...
"""
import sys, os, numpy as np
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run, rounds
def box(a, lab, r):
    """sum over (2r+1)^2 window of same-label pixels: returns (sum of a) given a 2D array and labels"""
    H, W = a.shape
    out = np.zeros_like(a)
    pa = np.pad(a, r); pl = np.pad(lab, r, constant_values=-1)
    for dy in range(2*r+1):
        for dx in range(2*r+1):
            sl = pl[dy:dy+H, dx:dx+W]
            out += np.where(sl == lab, pa[dy:dy+H, dx:dx+W], 0.0)
    return out
for d in sys.argv[1:]:
    e = run.read_exr(os.path.join(d, 'img.exr'))
    H, W = e['spp'].shape[:2]
    final = e['predicted.final_factor'][..., 0].ravel(); spp = e['spp'][..., 0].ravel()
    lab = e['region'][..., 0].astype(np.int64)
    n = final.size
    dumps = []
    for f in sorted(x for x in os.listdir(d) if x.startswith('pass_')):
        a = np.fromfile(os.path.join(d, f), dtype='<f8').reshape(8, n)
        dumps.append(dict(zip(rounds.ROWS, a)))
    gathers = []  # (rho, k) at each gather
    print(d)
    for r in dumps:
        if r['gather_s'][0] > 0:
            gathers.append((r['rho_gather'], r['k']))
        u = lambda rho: rho * r['rel'] + np.maximum(1 - rho, 0) * r['tex']
        ut = u(final)
        L = lambda rho: rounds.neyman_loss(u(rho), ut, r['cost'])
        rho, k = gathers[-1]
        res = {'used': L(r['rho_used']), 'raw': L(rho)}
        kend = spp.astype(float) if os.environ.get('ORACLE') else r['k'] * spp.sum() / r['k'].sum()
        for b0 in (0.3, 0.5, 0.7):
            res['prior%.1f' % b0] = L(np.minimum(rho * (np.maximum(kend, k) / np.maximum(k, 1)) ** b0, np.maximum(rho, 1)))
        if len(gathers) >= 2:
            (ra, ka), (rb, kb) = gathers[-2], gathers[-1]
            ok = (ka >= 1) & (kb > ka) & (ra > 0) & (rb > 0)
            x = np.where(ok, np.log(np.where(ok, kb / np.maximum(ka, 1), 1)), 0)
            y = np.where(ok, np.log(np.where(ok, rb / np.where(ra > 0, ra, 1), 1)), 0)
            for rr in (2, 5, 10):
                sxx = box((x * x).reshape(H, W), lab, rr).ravel(); sxy = box((x * y).reshape(H, W), lab, rr).ravel()
                b = np.where(sxx > 1e-6, np.clip(sxy / np.maximum(sxx, 1e-12), -0.5, 0.9), 0)
                res['pool%d' % rr] = L(np.minimum(rb * (np.maximum(kend, kb) / np.maximum(kb, 1)) ** b, np.maximum(rb, 1)))
            # per region
            bs = np.zeros(n)
            for l in np.unique(lab):
                m = (lab.ravel() == l)
                sxx = (x[m] ** 2).sum(); bs[m] = np.clip((x[m] * y[m]).sum() / sxx, -0.5, 0.9) if sxx > 1e-6 else 0
            res['region'] = L(np.minimum(rb * (np.maximum(kend, kb) / np.maximum(kb, 1)) ** bs, np.maximum(rb, 1)))
        res['final'] = L(final)
        print('  k %.2f ' % (r['k'].sum() / spp.sum()) + ' '.join('%s=%.4f' % kv for kv in res.items()))
