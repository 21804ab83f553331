#!/usr/bin/env python3
"""Where covariance_adaptive's wall time goes (issue 6, session 10): per phase and per progressive pass.

Renders each scene (half resolution, as decompose.py) with `covariance_adaptive --time B` and
`COVTRACE_ROUNDS=1`, then prints and records:

- the `--json` phases as shares of the wall time (grid, covariance, plan, sampling and its parts
  `sampling.steer`, `.steer.factors` (the steering gather), `.merge`, `.idle`, reconstruction);
- the per-pass table the binary prints (kind, samples, steering / gather / sampling / merge seconds, the
  threads' busy share of the sampling, samples per busy thread-second);
- the placement's cost: CPU seconds per sample averaged uniformly over the pixels (what a uniform
  allocation would pay) against the mean over the adaptive's samples (the `seconds` and `spp` AOVs).

Writes <out>/rounds.json (entry <label>). Use the venv python (/work/wt/venv/bin/python). Note the load average:
on a loaded machine the busy share is the machine's, not the render's.
"""
import json
import os
import subprocess
import tempfile
import time

import numpy as np

import cli
import decompose
import run

HERE = os.path.dirname(os.path.abspath(__file__))


def render(binary, scene, exr, seed, seconds, defines):
    stats = exr[:-4] + ".json"
    cmd = [binary, "render", scene, "-o", exr, "--json", stats, "--threads", "2", "--seed", str(seed), "--quiet",
           "--time", "%.3f" % seconds] + sum((["-D", "%s=%s" % kv] for kv in defines.items()), [])
    p = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, COVTRACE_ROUNDS="1"))
    if p.returncode != 0:
        raise RuntimeError("covtrace failed (%s): %s" % (" ".join(cmd), p.stderr.strip()[-500:]))
    with open(stats) as f:
        st = json.load(f)
    lines = [l.split() for l in p.stderr.splitlines() if l.strip()]
    head = lines[0]
    passes = [dict(zip(head, [int(v) if v.isdigit() else (v if v.isalpha() else float(v)) for v in l])) for l in lines[1:]]
    return st, passes


ROWS = ["k", "n", "rho_used", "rho_gather", "rel", "tex", "cost", "gather_s"]


def neyman_loss(u_est, u_true, cost):
    """Relative excess of the summed variance sum(u_true / n) when n (at a fixed total cost) is Neyman's for the per-sample
    variances u_est instead of u_true (n ~ sqrt(u / c)): [sum sqrt(u_est c)] [sum u_true sqrt(c / u_est)] / (sum sqrt(u_true c))^2 - 1."""
    ok = (u_est > 0) & (u_true > 0) & (cost > 0)
    a, b, c = u_est[ok], u_true[ok], cost[ok]
    return float(np.sum(np.sqrt(a * c)) * np.sum(b * np.sqrt(c / a)) / np.sum(np.sqrt(b * c)) ** 2 - 1.0)


def factors(d, log):
    """Staleness of the steering's gather factors rho in one render dumped with COVTRACE_FACTORS=d (d/img.exr its image with
    diagnostic_aovs): per variance-driven pass, the rho it used against the final samples' (`predicted.final_factor`) and
    the model's loss of allocating with it (`neyman_loss` of the per-sample variances rho rel + (1 - rho) tex)."""
    e = run.read_exr(os.path.join(d, "img.exr"))
    final = e["predicted.final_factor"][..., 0].ravel()
    spp = e["spp"][..., 0].ravel()
    n = final.size
    out = []
    for f in sorted(x for x in os.listdir(d) if x.startswith("pass_") and x.endswith(".f64")):
        a = np.fromfile(os.path.join(d, f), dtype="<f8").reshape(len(ROWS), n)
        r = dict(zip(ROWS, a))
        u = lambda rho: rho * r["rel"] + np.maximum(1.0 - rho, 0.0) * r["tex"]
        ut, uu, ug = u(final), u(r["rho_used"]), u(r["rho_gather"])
        w = ut / ut.sum()
        lr = np.log(np.maximum(r["rho_used"], 1e-6) / np.maximum(final, 1e-6))
        row = {"pass": int(f[5:8]), "k_share": float(r["k"].sum() / spp.sum()), "gather_s": float(r["gather_s"][0]),
               "wmean_log_used_final": float((w * lr).sum()), "wmean_abs_log_used_final": float((w * np.abs(lr)).sum()),
               "loss_used": neyman_loss(uu, ut, r["cost"]), "loss_last_gather": neyman_loss(ug, ut, r["cost"]),
               "loss_rho1": neyman_loss(u(np.ones(n)), ut, r["cost"])}
        row["wmean_log_gather_final"] = float((w * np.log(np.maximum(r["rho_gather"], 1e-6) / np.maximum(final, 1e-6))).sum())
        out.append(row)
        log("  pass %(pass)d at %(k_share).2f of the final samples, gather %(gather_s).2f s: ln(rho_used/rho_final) weighted mean "
            "%(wmean_log_used_final)+.3f, |.| %(wmean_abs_log_used_final).3f; Neyman loss with rho_used %(loss_used).4f, "
            "the last gather's %(loss_last_gather).4f (its ln ratio %(wmean_log_gather_final)+.3f), rho = 1 %(loss_rho1).4f" % row)
    if out:
        # The final counts against Neyman's at their cost, with the last pass's variances and costs and the final rho.
        ut, c = u(final), r["cost"]
        ok = (ut > 0) & (c > 0) & (spp > 0)
        actual = np.sum(ut[ok] / spp[ok])
        best = np.sum(np.sqrt(ut[ok] * c[ok])) ** 2 / np.sum(spp[ok] * c[ok])
        log("  final counts: summed variance / Neyman's at their cost %.4f (mean spp %.1f)" % (actual / best, spp.mean()))
        out.append({"final_over_neyman": float(actual / best), "spp_mean": float(spp.mean())})
    return out


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes")
    ap.add_argument("--seed", type=int, default=1)
    cli.add(ap, "budget-factor", "binary", "label", "out")
    ap.add_argument("--factors", nargs="*", default=None, metavar="DIR",
                    help="only analyse renders dumped with COVTRACE_FACTORS=DIR (DIR/img.exr with diagnostic_aovs): see `factors`")
    args = ap.parse_args()
    log = cli.log
    if args.factors is not None:
        for d in args.factors:
            log(d)
            factors(d, log)
        return
    os.makedirs(args.out, exist_ok=True)
    result_path = os.path.join(args.out, "rounds.json")
    results = json.load(open(result_path)) if os.path.isfile(result_path) else {}
    entry = {"commit": decompose.head_commit(), "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
             "load_average": os.getloadavg(), "scenes": {}}
    with tempfile.TemporaryDirectory(prefix="covtrace-rounds-") as tmp:
        binary = decompose.private_binary(args.binary, tmp)
        for name in args.scenes.split(","):
            cfg, src, width, height, ct = decompose.scaled_resolution(name, binary, 2, 0.5, log)
            scene = decompose.variant(src, "adaptive", tmp, {})
            exr = os.path.join(tmp, "ad.exr")
            st, passes = render(binary, scene, exr, args.seed, cfg["budget"] * args.budget_factor, ct.defines)
            e = run.read_exr(exr)
            spp, sec = e["spp"][..., 0].astype(np.float64), e["seconds"][..., 0].astype(np.float64)
            uniform = float((sec / np.maximum(spp, 1)).mean())
            placed = float(sec.sum() / max(spp.sum(), 1))
            T = st["wall_seconds"]
            log("  %.2f s, mean spp %.1f, load %s" % (T, st["spp_mean"], " ".join("%.1f" % l for l in os.getloadavg())))
            for k, v in st["phases"].items():
                log("    %-24s %6.3f s  %5.1f %%" % (k, v, 100 * v / T))
            for p in passes:
                log("    " + " ".join("%s=%s" % kv for kv in p.items()))
            log("    CPU per sample: uniform over pixels %.3g us, the adaptive's samples %.3g us (x%.3f)" % (
                1e6 * uniform, 1e6 * placed, placed / uniform))
            entry["scenes"][name] = {"wall_seconds": T, "spp_mean": st["spp_mean"], "phases": st["phases"],
                                     "passes": passes, "cpu_per_sample_uniform": uniform,
                                     "cpu_per_sample_placed": placed}
    results[args.label] = entry
    with open(result_path, "w") as f:
        json.dump(results, f, indent=1)
    log("wrote " + result_path)


if __name__ == "__main__":
    main()
