"""AUTO-07p's demo ``bvp`` and ``examples/auto_bvp.py`` side by side.

The problem (AUTO-07p demos/bvp): ``u'' = -(p1 pi)**2 u + u**2``, ``u(0) = u(1) = 0``,
``p2 = int_0^1 u``, continued in p1 with p2 free. AUTO runs as bvp.auto does it:
the zero branch (IRS=0, ISW=1), then from each of its five BPs both directions
(ISW=-1, DSMAX=10, UZR={2: [-6, -3, 3, 6]}, UZSTOP={1: [0, 5.5], 2: [-9, 9]};
the second run with DS reversed), i.e. 11 runs of the executable.

AUTO settings (fort.2 written here, the rest as in demos/bvp/c.bvp):

* ``demo``: c.bvp unchanged (NTST=20, IAD=3, EPSL=EPSU=1e-7, EPSS=1e-5, JAC=0,
  NMX=200): the demo as shipped, timed.
* ``tight``: NTST=100 (and 50, 200 for the convergence check), EPSL=EPSU=EPSS=1e-10,
  JAC=1 with the analytic derivatives of bvpjac.f90 (written by anchor_auto_bvp.sh),
  NMX=NPR=2000. Both changes beyond NTST/EPS are needed, measured: with the demo's
  JAC=0 at EPSS=1e-10 the fold test function stalls at a ~1e-12 finite-difference
  floor, AUTO's location loop ends after ITMX=8 iterations with "Possible special
  point" and the two folds are not reported; with NMX=200 the branches from p1=2
  end (EP) at p1 ~ 2.09 before reaching p2 = +-9, because at EPS=1e-10 Newton
  needs NWTN=3 iterations and AUTO then never enlarges the step.
* ``tight_fd``: as ``tight`` but the demo's own bvp.f90 with JAC=0 (run once, to
  record the lost folds).

AUTO's output (fort.7, fort.8) carries 11 significant digits (ES19.10).

elastobif: ``examples/auto_bvp.py``'s ``main(quiet=True)`` (automatic N), the same
call at fixed N = 32, 48, 64, and without eigenvalues (``eigen=False``).

usage: python benchmarks/anchor_auto_bvp.py EXE_DIR WORK_DIR [REPEATS]
  (normally via benchmarks/anchor_auto_bvp.sh, which builds AUTO and the executables
  in a scratch directory). Writes results_dir()/auto_bvp.json.
"""

from __future__ import annotations

import json
import os
import re
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import auto_bvp as ex  # noqa: E402
from _machine import machine_info, results_dir  # noqa: E402

import elastobif as eb  # noqa: E402

ENV = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
BP_LABELS = (2, 3, 4, 5, 6)      # the zero branch's BPs (label 1 = EP at p1 = 0)

SETTINGS = {
    "demo": dict(exe="bvp", ntst=20, epsl=1e-7, epsu=1e-7, epss=1e-5, jac=0, nmx=200),
    "tight": dict(exe="bvpjac", ntst=100, epsl=1e-10, epsu=1e-10, epss=1e-10, jac=1, nmx=2000),
    "tight_fd": dict(exe="bvp", ntst=100, epsl=1e-10, epsu=1e-10, epss=1e-10, jac=0, nmx=2000),
}


def fort2(s, irs, isw, ds, dsmax, tail):
    return f"""e = 'bvp'
NDIM=   2, IPS =   4, IRS =   {irs}, ILP =   1
ICP =  [1, 2]
NTST=  {s['ntst']}, NCOL=   4, IAD =   3, ISP =   2, ISW = {isw}, IPLT= 0, NBC= 2, NINT= 1
NMX=  {s['nmx']}, NPR=  {s['nmx']}, MXBF=  10, IID =   2, ITMX= 8, ITNW= 5, NWTN= 3, JAC= {s['jac']}
EPSL= {s['epsl']:g}, EPSU = {s['epsu']:g}, EPSS = {s['epss']:g}
DS  =   {ds}, DSMIN= 0.001, DSMAX=   {dsmax}, IADS=   1
NPAR = 2, THL =  {{}}, THU =  {{}}
{tail}"""


def run_exe(exe_dir, exe, wd, c_text, fort3=None):
    """One AUTO run in wd; returns (wall s, AUTO's own Total Time s, cpu s, rows of fort.7, fort.8 path)."""
    wd.mkdir(parents=True, exist_ok=True)
    for f in ("fort.3", "fort.7", "fort.8", "fort.9"):
        (wd / f).unlink(missing_ok=True)
    (wd / "fort.2").write_text(c_text)
    if fort3 is not None:
        (wd / "fort.3").write_bytes(Path(fort3).read_bytes())
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run([str(Path(exe_dir) / f"{exe}.exe")], cwd=wd, env=ENV, capture_output=True, text=True)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(p.stdout + p.stderr)
    own = float(re.findall(r"Total Time\s+(\S+)", p.stdout)[-1])
    rows = []
    for line in (wd / "fort.7").read_text().splitlines():
        f = line.split()
        if len(f) == 9 and f[0] != "0":
            rows.append({"BR": int(f[0]), "PT": int(f[1]), "TY": int(f[2]), "LAB": int(f[3]),
                         "p1": float(f[4]), "p2": float(f[8]), "text": f[4] + " " + f[8]})
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, own, cpu, rows, wd / "fort.8"


def auto_demo(exe_dir, work, name):
    """The whole demo (11 runs) with setting ``name``; returns totals and the special points."""
    s = SETTINGS[name]
    w = Path(work) / name
    wall, own, cpu, rows, f8 = run_exe(exe_dir, s["exe"], w / "zero", fort2(s, 0, 1, 0.2, 0.2, "UZSTOP = {1: [0.0, 5.5]}\n"))
    out = {"BP": [r["p1"] for r in rows if r["TY"] == 6], "BP_text": [r["text"] for r in rows if r["TY"] == 6],
           "LP": [], "UZ_p2_3_from_BP1": [], "points": {"zero": len(rows)}, "end_types": {}}
    tail = "UZR = {2: [-6.0, -3.0, 3.0, 6.0]}\nUZSTOP = {1: [0.0, 5.5], 2: [-9.0, 9.0]}\n"
    for k, lab in enumerate(BP_LABELS):
        for ds in (0.2, -0.2):
            key = f"BP{k + 1}{'+' if ds > 0 else '-'}"
            w2, o2, c2, r2, _ = run_exe(exe_dir, s["exe"], w / key, fort2(s, lab, -1, ds, 10, tail), fort3=f8)
            wall, own, cpu = wall + w2, own + o2, cpu + c2
            out["points"][key] = len(r2)
            out["end_types"][key] = r2[-1]["TY"]
            for r in r2:
                if r["TY"] == 5:
                    out["LP"].append({"from": f"BP{k + 1}", "p1": r["p1"], "p2": r["p2"], "text": r["text"]})
                if r["TY"] == -4 and k == 0 and abs(r["p2"] - 3.0) < 1e-4:   # UZ p2 = 3 (to EPSS)
                    out["UZ_p2_3_from_BP1"].append({"p1": r["p1"], "p2": r["p2"], "text": r["text"]})
    out["LP"].sort(key=lambda d: d["p1"])
    out["setting"] = s
    return wall, own, cpu, out


def eb_run(N=None, eigen=None):
    if N is None and eigen is None:
        return ex.main(quiet=True)
    return eb.continuation(ex.auto_bvp(), "p1", stop=5.5, bounds=(0.0, 5.5), monitor_max=9.0, N=N, eigen=eigen)


def eb_values(diag):
    bps = sorted(s.value for s in diag.special if s.kind == "BP")
    lps = sorted(((s.value, s.phi0, diag.branches[s.branch].parent) for s in diag.special if s.kind == "LP"))
    uz = [sol.params["p1"] for bi, sol in eb.crossings(diag, "p2", 3.0) if diag.branches[bi].parent == "BP1"]
    return {"BP": bps, "LP": [{"from": f, "p1": v, "p2": p} for v, p, f in lps], "UZ_p2_3_from_BP1": uz,
            "points": [len(b) for b in diag.branches], "N": sorted({b.N for b in diag.branches}),
            "problems": diag.problems()}


def stats(ts):
    return {"median": statistics.median(ts), "min": min(ts), "max": max(ts), "n": len(ts)}


def compare(auto, ebv):
    """AUTO's values next to elastobif's and their differences (elastobif - AUTO)."""
    rows = []
    for i, (a, e) in enumerate(zip(auto["BP"], ebv["BP"])):
        rows.append({"what": f"BP{i + 1} p1", "auto": a, "elastobif": e, "diff": e - a})
    for a, e in zip(auto["LP"], ebv["LP"]):
        rows.append({"what": f"LP from {a['from']} p1", "auto": a["p1"], "elastobif": e["p1"], "diff": e["p1"] - a["p1"]})
        rows.append({"what": f"LP from {a['from']} p2", "auto": a["p2"], "elastobif": e["p2"], "diff": e["p2"] - a["p2"]})
    for a, e in zip(auto["UZ_p2_3_from_BP1"], ebv["UZ_p2_3_from_BP1"]):
        rows.append({"what": "p2 = 3 from BP1: p1", "auto": a["p1"], "elastobif": e, "diff": e - a["p1"]})
    return rows


def main():
    exe_dir, work = sys.argv[1], sys.argv[2]
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 7
    res = {"machine": machine_info(), "repeats": repeats,
           "auto_commit": os.environ.get("ABVP_AUTO_COMMIT", "unknown")}

    # 1. values: AUTO's convergence in NTST (tight setting), the FD-Jacobian run, the shipped demo
    conv = {}
    for n in (50, 100, 200):
        SETTINGS[f"tight{n}"] = dict(SETTINGS["tight"], ntst=n)
        conv[n] = auto_demo(exe_dir, work, f"tight{n}")[3]
        print(f"AUTO NTST={n}: BP {conv[n]['BP']} LP {[(d['p1'], d['p2']) for d in conv[n]['LP']]} "
              f"p2=3 {[d['p1'] for d in conv[n]['UZ_p2_3_from_BP1']]}", flush=True)
    res["auto_ntst"] = conv
    res["auto_tight_fd"] = auto_demo(exe_dir, work, "tight_fd")[3]
    res["auto_demo"] = auto_demo(exe_dir, work, "demo")[3]
    print("AUTO JAC=0 NTST=100 EPS=1e-10: LPs", res["auto_tight_fd"]["LP"], flush=True)
    print("AUTO demo as shipped: LPs", [(d["p1"], d["p2"]) for d in res["auto_demo"]["LP"]], flush=True)

    # 2. elastobif at fixed N and the automatic choice
    ebv = {}
    for N in (32, 48, 64, None):
        key = "auto" if N is None else str(N)
        ebv[key] = eb_values(eb_run() if N is None else eb_run(N=N))
        print(f"elastobif N={key}: BP {ebv[key]['BP']} LP {[(d['p1'], d['p2']) for d in ebv[key]['LP']]} "
              f"p2=3 {ebv[key]['UZ_p2_3_from_BP1']} N used {ebv[key]['N']}", flush=True)
    res["elastobif_N"] = ebv
    res["comparison"] = compare(conv[100], ebv["auto"])
    res["comparison_ntst200"] = compare(conv[200], ebv["auto"])
    for r in res["comparison"]:
        print(f"  {r['what']:22s} AUTO {r['auto']:.10e}  eb {r['elastobif']:.15e}  diff {r['diff']:+.2e}")

    # 3. timing, one sitting, interleaved: AUTO demo, AUTO tight, eb (eigen default), eb eigen=False
    eb_run()
    eb_run(eigen=False)                                         # warm: CasADi graphs
    auto_demo(exe_dir, work, "demo")
    auto_demo(exe_dir, work, "tight")                           # warm: page cache
    T = {k: {"wall": [], "cpu": []} for k in ("auto_demo", "auto_tight", "eb", "eb_no_eigen")}
    res["loadavg_timing_start"] = list(os.getloadavg())
    for _ in range(repeats):
        for k in ("demo", "tight"):
            wall, own, cpu, _o = auto_demo(exe_dir, work, k)
            T[f"auto_{k}"]["wall"].append(wall)
            T[f"auto_{k}"]["cpu"].append(cpu)
            T[f"auto_{k}"].setdefault("own", []).append(own)
        for k, kw in (("eb", {}), ("eb_no_eigen", {"eigen": False})):
            c, t = time.process_time(), time.perf_counter()
            d = eb_run(**kw)
            T[k]["wall"].append(time.perf_counter() - t)
            T[k]["cpu"].append(time.process_time() - c)
            T[k]["points"] = [len(b) for b in d.branches]
    res["loadavg_timing_end"] = list(os.getloadavg())
    res["timing"] = {k: {m: stats(v) if isinstance(v, list) and m != "points" else v for m, v in d.items()}
                     for k, d in T.items()}
    res["timing"]["auto_demo"]["points"] = res["auto_demo"]["points"]
    res["timing"]["auto_tight"]["points"] = conv[100]["points"]
    for k, d in res["timing"].items():
        print(f"{k:12s} wall median {1e3 * d['wall']['median']:8.1f} ms  [{1e3 * d['wall']['min']:.1f}, "
              f"{1e3 * d['wall']['max']:.1f}]  cpu {1e3 * d['cpu']['median']:.1f} ms  points {d['points']}")
    e = res["timing"]["eb"]["wall"]["median"]
    ne = res["timing"]["eb_no_eigen"]["wall"]["median"]
    for k in ("auto_demo", "auto_tight"):
        a = res["timing"][k]["wall"]["median"]
        print(f"ratio eb/{k}: eigen {e / a:.1f}, no eigen {ne / a:.1f}")
    out = results_dir() / "auto_bvp.json"
    out.write_text(json.dumps(res, indent=1, default=str))
    print("wrote", out)


if __name__ == "__main__":
    main()
