"""Equal-time measurement of `covariance_adaptive` against `path` (issue 6, step 1).

For each scene: a long path-traced reference (cached in /tmp/adaptive), then `path` at a few sample
counts and `covariance_adaptive` (the scene's `path` integrator nested in it), all at a reduced
resolution. Relative MSE = mean over pixels and RGB of (x - r)^2 / (r^2 + 1e-2). Cost = the child
process's CPU seconds minus the scene's load CPU (measured with `covtrace info`), so that the result
does not depend on how loaded this shared machine is. Path tracing's error is fitted as C / t (an
unbiased Monte Carlo estimator), giving the time path tracing needs to reach the adaptive error; the
ratio to the adaptive time is issue 6's figure of merit (goal >= 6).

usage: measure.py COVTRACE_BINARY [--scenes snooker,helicopter] [--threads N] [--adaptive-args ...]
Environment: ADAPTIVE_PARAMS='k=2,min_spp=1' (XML parameters of covariance_adaptive).
"""
import json, os, re, resource, subprocess, sys, time
import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
WORK = "/tmp/adaptive"
SCENES = {
    "snooker": ("fig5_9_snooker.xml", 200, 112),
    "helicopter": ("fig5_11_helicopter.xml", 160, 120),
}
REF_SPP = 8192


def read_exr(path):
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    b = mi.Bitmap(path)
    a = np.array(b, dtype=np.float64)
    names = [f.name for f in b.struct_()]
    return {n: a[..., i] for i, n in enumerate(names)}


def rgb(path):
    c = read_exr(path)
    return np.stack([c["R"], c["G"], c["B"]], -1)


def rel_mse(x, r):
    return float(np.mean((x - r) ** 2 / (r ** 2 + 1e-2)))


def cpu_run(args):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def scene_variant(name, params):
    """A copy of the scene next to the originals' textures and meshes, with covariance_adaptive around
    its path integrator."""
    src, _, _ = SCENES[name]
    d = os.path.join(WORK, "scenes")
    os.makedirs(d, exist_ok=True)
    for sub in ("textures", "meshes"):
        link = os.path.join(d, sub)
        if not os.path.exists(link):
            os.symlink(os.path.join(ROOT, "scenes", sub), link)
    text = open(os.path.join(ROOT, "scenes", src)).read()
    plain = os.path.join(d, src)
    open(plain, "w").write(text)
    extra = "".join(
        f'<{"integer" if re.fullmatch(r"-?[0-9]+", v) else ("string" if re.fullmatch(r"[a-z]+", v) else "float")} name="{k}" value="{v}"/>'
        for k, v in (p.split("=") for p in params if p)
    )
    text = re.sub(
        r'<integrator type="path">(.*?)</integrator>',
        lambda m: f'<integrator type="covariance_adaptive">{extra}<integrator type="path">{m.group(1)}</integrator></integrator>',
        text, count=1, flags=re.S)
    adaptive = os.path.join(d, src.replace(".xml", "_adaptive.xml"))
    open(adaptive, "w").write(text)
    return plain, adaptive


def main():
    exe = sys.argv[1]
    argv = sys.argv[2:]
    scenes = ["snooker", "helicopter"]
    threads = "1"
    while argv:
        a = argv.pop(0)
        if a == "--scenes":
            scenes = argv.pop(0).split(",")
        elif a == "--threads":
            threads = argv.pop(0)
    params = [p for p in os.environ.get("ADAPTIVE_PARAMS", "").split(",") if p]
    pt_spp = [int(s) for s in os.environ.get("PT_SPP", "4,16,64").split(",")]
    results = {}
    for name in scenes:
        plain, adaptive = scene_variant(name, params)
        _, w, h = SCENES[name]
        dims = ["-D", f"width={w}", "-D", f"height={h}"]
        ref = os.path.join(WORK, f"ref_{name}_{w}x{h}_{REF_SPP}.exr")
        if not os.path.exists(ref):
            print(f"[{name}] reference {REF_SPP} spp ...", flush=True)
            cpu_run([exe, "render", plain, *dims, "-D", f"spp={REF_SPP}", "--seed", "7", "-o", ref, "--quiet"])
        r = rgb(ref)
        load = cpu_run([exe, "info", plain, *dims])
        rows = []
        for spp in pt_spp:
            out = os.path.join(WORK, f"{name}_path_{spp}.exr")
            cpu = cpu_run([exe, "render", plain, *dims, "--spp", str(spp), "--threads", threads, "-o", out, "--quiet"]) - load
            rows.append({"spp": spp, "cpu": cpu, "rel_mse": rel_mse(rgb(out), r)})
            print(f"[{name}] path {spp:4d} spp: cpu {cpu:7.2f} s  relMSE {rows[-1]['rel_mse']:.5f}", flush=True)
        # Path tracing: rel_mse * t is constant for an unbiased estimator; fit it over the runs (the
        # reference's own noise adds ~rel_mse(spp) * spp / REF_SPP, ignored).
        c = float(np.median([q["rel_mse"] * q["cpu"] for q in rows]))
        runs = []
        budgets = [b for b in os.environ.get("ADAPTIVE_TIME", "").split(",") if b]
        for budget in [None] + budgets:
            tag = "predicted" if budget is None else f"time{budget}"
            out = os.path.join(WORK, f"{name}_adaptive_{tag}.exr")
            js = os.path.join(WORK, f"{name}_adaptive_{tag}.json")
            extra = [] if budget is None else ["--time", budget]
            cpu = cpu_run([exe, "render", adaptive, *dims, "--threads", threads, *extra, "-o", out, "--json", js, "--quiet"]) - load
            stats = json.load(open(js))
            e = rel_mse(rgb(out), r)
            need = c / e
            ph = {k: round(v, 3) for k, v in stats.get("phases", {}).items()}
            print(f"[{name}] adaptive {tag}: cpu {cpu:7.2f} s  relMSE {e:.5f}  spp {stats.get('spp_mean', 0):.2f}  wall phases {ph}", flush=True)
            print(f"[{name}]   path needs {need:.2f} s for that error: ratio {need / cpu:.2f} (goal >= 6)", flush=True)
            runs.append({"budget": budget, "cpu": cpu, "rel_mse": e, "stats": stats, "ratio": need / cpu})
        results[name] = {"path": rows, "path_c": c, "adaptive": runs}
    json.dump(results, open(os.path.join(WORK, "measure.json"), "w"), indent=1)


if __name__ == "__main__":
    main()
