#!/usr/bin/env python3
"""Error of the covariance buffer against a converged one, per tracer setting (cost11, session 11).

For each scene: a reference buffer (`--ref-paths` paths per pixel, one chain per path, its own seed), then
`covtrace covariance` for each `--chains` value (`--chains-per-path`) and seed; per pixel lit in the reference, the relative
Frobenius error of cov2 (|cov2 - ref|_F / |ref|_F) and the log ratio of the traces. Prints median, 95th
percentile and mean log ratio (bias) per setting, with the mean over seeds.

Usage: chains.py --binary BIN [--scenes fig5_11_helicopter,fig5_9_snooker] [--chains 0,0.4] [--seeds 1,2,3]
       [--width 160] [--ref-paths 160] [--extra "--diffuse-vertices 1"] [--json out.json]
"""
import argparse, json, os, subprocess, sys, tempfile
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
RES = {"fig5_11_helicopter": (320, 240), "fig5_9_snooker": (400, 225), "fig5_8_phong_spheres": (384, 192),
       "fig5_6_dof_checkerboard": (256, 256), "fig5_7_moving_checkerboard": (256, 256)}


def read(path):
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    b = mi.Bitmap(path)
    names = [f.name for f in b.struct_()]
    a = np.array(b)
    ch = {n: a[..., i].astype(np.float64) for i, n in enumerate(names)}
    cov2 = np.stack([ch["cov2.xx"], ch["cov2.xy"], ch["cov2.xy"], ch["cov2.yy"]], -1)
    return cov2, ch["cov.luminance"]


def run(binary, scene, out, width, height, paths, seed, chains, extra, cache=None):
    if cache and os.path.exists(cache):
        return cache
    cmd = [binary, "covariance", os.path.join(ROOT, "scenes", scene + ".xml"), "-o", out, "--paths", str(paths),
           "--seed", str(seed), "--threads", "2", "--quiet", "-D", f"width={width}", "-D", f"height={height}"]
    if chains is not None:
        cmd += ["--chains-per-path", str(chains)]
    cmd += extra
    subprocess.run(cmd, check=True)
    if cache:
        os.replace(out, cache)
        return cache
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", required=True)
    ap.add_argument("--ref-binary", help="binary of the reference (default --binary)")
    ap.add_argument("--scenes", default="fig5_11_helicopter,fig5_9_snooker")
    ap.add_argument("--chains", default="0,0.4", help="values of --chains-per-path (0: one chain per path)")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--paths", type=int, default=10)
    ap.add_argument("--ref-paths", type=int, default=160)
    ap.add_argument("--extra", default="", help="more covariance options for the tested runs")
    ap.add_argument("--cache", default="/tmp/chains_ref", help="folder for the reference buffers")
    ap.add_argument("--json")
    a = ap.parse_args()
    os.environ.setdefault("COVTRACE_SHARED", "/work/shared")
    os.makedirs(a.cache, exist_ok=True)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for scene in a.scenes.split(","):
            w0, h0 = RES[scene]
            w, h = a.width, round(a.width * h0 / w0)
            ref_path = run(a.ref_binary or a.binary, scene, os.path.join(tmp, "ref.exr"), w, h, a.ref_paths, 1000, 0, [],
                           cache=os.path.join(a.cache, f"{scene}_{w}x{h}_{a.ref_paths}.exr"))
            ref, ref_lum = read(ref_path)
            lit = (ref_lum > 0) & (np.linalg.norm(ref, axis=-1) > 0)
            rn = np.linalg.norm(ref, axis=-1)[lit]
            rt = (ref[..., 0] + ref[..., 3])[lit]
            for c in a.chains.split(","):
                rows = []
                for s in a.seeds.split(","):
                    cov, _ = read(run(a.binary, scene, os.path.join(tmp, "t.exr"), w, h, a.paths, int(s), float(c), a.extra.split()))
                    e = np.linalg.norm(cov - ref, axis=-1)[lit] / rn
                    tr = (cov[..., 0] + cov[..., 3])[lit]
                    ok = tr > 0
                    rows.append({"seed": int(s), "median": float(np.median(e)), "p95": float(np.percentile(e, 95)),
                                 "mean_log_trace_ratio": float(np.mean(np.log(tr[ok] / rt[ok]))),
                                 "unlit": int((~ok).sum())})
                m = {k: float(np.mean([r[k] for r in rows])) for k in ("median", "p95", "mean_log_trace_ratio")}
                out[f"{scene}/chains={c}"] = {"seeds": rows, "mean": m, "pixels": int(lit.sum()), "film": [w, h]}
                print(f"{scene} {w}x{h} chains={c} {a.extra}: median {m['median']:.3f} p95 {m['p95']:.3f} "
                      f"mean log tr ratio {m['mean_log_trace_ratio']:+.4f} unlit {[r['unlit'] for r in rows]}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
