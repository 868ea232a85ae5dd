"""Print the README's benchmark tables from the JSON that the benchmark scripts saved.

Usage: python benchmarks/summarize.py > /tmp/tables.md   (no JAX, reads benchmarks/results/)
The README's tables are pasted from this output, so they match what the benchmarks measured.
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def _load(name):
    p = RESULTS / f"{name}.json"
    return json.loads(p.read_text()) if p.exists() else None


def _table(head, rows):
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def gp():
    d = _load("gp")
    if not d:
        return ""
    f = d["fogpr"]
    rows = [(k.split("_")[0], v["d"], f"{v['scan_us']:.0f}", f"{v['call_us']:.0f}")
            for k, v in f.items()]
    s = ["**FO-GPR update + predict per step** (M = 300, p = 6, float64, one thread; µs)",
         _table(["replacement", "d", "in a scan", "per Python call"], rows), ""]
    n = d["numpy_refit"]
    rows = [(N, f"{v['scan_us']:.0f}", f"{n[N]['us']:.0f}") for N, v in d["standard_gpr"].items()]
    s += ["**Standard GPR** (Cholesky refit every step) vs numpy/scipy refit + predict (µs)",
          _table(["N", "JAX, in a scan", "numpy/scipy"], rows), "",
          f"FO-GPR in a scan vs numpy/scipy refit at N = 300: **{d['speedup_vs_numpy_N300']:.0f}×**.",
          ""]
    r = d.get("vs_numpy_N300", {})
    if "floor_read_write_call" in r:
        rows = [("numpy/scipy refit + predict, N = 300", f"{r['numpy_refit']:.0f}", "1"),
                ("FO-GPR update + predict, `gp.fast` per call", f"{r['fogpr_fast_call']:.0f}",
                 f"{r['ratio_per_call']:.1f}"),
                ("the same in a scan", f"{r['fogpr_fused_scan']:.0f}", f"{r['ratio_scan']:.1f}"),
                ("floor: an empty call donating A⁻¹", f"{r['floor_empty_call']:.0f}", ""),
                ("floor: the call reading A⁻¹ once", f"{r['floor_read_call']:.0f}", ""),
                ("floor: the call's read + rank-2 write of A⁻¹, nothing else",
                 f"{r['floor_read_write_call']:.0f}", f"{r['ratio_bound_per_call']:.1f}"),
                ("the two passes alone, in a scan", f"{r['passes_in_scan']:.0f}", "")]
        s += ["**Per call against a refit, and the floor of a per-call step** (M = N = 300, d = 6; "
              "same interleaved rounds; refit / row per round, median)",
              _table(["what", "µs per step", "refit / it"], rows), ""]
    dr = d["drift"]
    ns = list(dr["stable"])
    rows = [(v, *(f"{dr[v][n]['rel_err']:.1e}" for n in ns)) for v in dr]
    s += ["**Drift**: relative error of the predicted mean vs an exact GP on the stored points "
          "after n replacements (σ_n = 1e-3)", _table(["variant", *ns], rows), ""]
    vm = d.get("vmap", {})
    if vm:
        rows = [(B, f"{v['batch_us'] / 1e3:.1f}", f"{v['per_model_us']:.0f}") for B, v in vm.items()]
        s += ["**vmapped FO-GPR** (one jitted call per batch step, CPU)",
              _table(["B", "ms / batch step", "µs / model"], rows), ""]
    s.append(f"_{d['meta'].get('time', '')}, load average {d['meta'].get('loadavg', ['?'])[0]:.1f}_")
    return "\n".join(s)


def features():
    d = _load("features")
    if not d:
        return ""
    rows = {}
    for r in d["rows"]:
        rows.setdefault(r["spec"], {})[(r["N"], r["B"])] = r["ms_per_set"]
    Ns = sorted({r["N"] for r in d["rows"]})
    head = ["spec", *(f"N={n}" for n in Ns), "N=1000, B=64"]
    body = [(spec, *(f"{v.get((n, 1), float('nan')):.2f}" for n in Ns),
             f"{v.get((1000, 64), float('nan')):.2f}") for spec, v in rows.items()]
    sm = d["smoothness"]
    return "\n".join([
        "**Features**, ms per point set (one thread, float32 points, median)",
        _table(head, body), "",
        f"Soft vs hard histogram bins on a slowly bending towel: largest per-step change "
        f"{sm['soft']['max_dx']:.4f} vs {sm['hard']['max_dx']:.4f}."])


def controller():
    d = _load("controller")
    if not d:
        return ""
    one = lambda r: "—" if r.get("one_kernel_us") is None else f"{r['one_kernel_us']:.0f}"  # noqa: E731
    rows = [(r["kind"], r.get("replacement") or "—", r["d"], r["M"], f"{r['per_call_us']:.0f}", one(r),
             f"{r['in_scan_us']:.0f}", f"{r['rate_hz']:.0f}") for r in d["rows"]]
    return "\n".join(["**Controller step** (learn + predict + sample; one thread)",
                      _table(["model", "replacement", "d", "M", "µs per call (robot_loop)",
                              "µs per call (one kernel)", "µs in a scan", "Hz per call"], rows)])


def sim():
    d = _load("sim_cpu")
    out = []
    if d:
        tab = {}
        for r in d["rows"]:
            tab.setdefault((r["scene"], r["backend"], r["substeps"]), {})[r["B"]] = r["steps_per_s"]
        Bs = sorted({r["B"] for r in d["rows"]})
        rows = [(sc, be, sub, *(f"{v.get(B, float('nan')):.0f}" for B in Bs))
                for (sc, be, sub), v in sorted(tab.items())]
        out += ["**Scenes**, env-steps/s on this CPU (one env-step = `substeps` physics steps)",
                _table(["scene", "backend", "substeps", *(f"B={B}" for B in Bs)], rows), ""]
    r = _load("robot")
    if r:
        rows = [(x["B"], f"{x['ik_step_ms']:.2f}", f"{x['ik_world_steps_per_s']:.0f}",
                 f"{x['mjx_control_world_steps_per_s']:.0f}",
                 f"{x['c_rollout_control_world_steps_per_s']:.0f}") for x in r["rows"]]
        out += ["**Kinematic vs dynamic YuMi** per control step (world-steps/s)",
                _table(["B", "IK step ms", "IK", "MJX dynamics", "MuJoCo C dynamics"], rows)]
    return "\n".join(out)


def physics(name="physics_success"):
    d = _load(name)
    if not d or "rows" not in d or not d["rows"] or "condition" not in d["rows"][0]:
        return ""
    m = d["meta"]
    first = int(str(m["seeds"]).split("-")[0])
    seen = (f"tuning seeds: tuning used {m['tuning_seeds']}" if first < 100
            else f"never used for tuning; tuning: {m['tuning_seeds']}")
    tab = {}
    for r in d["rows"]:
        tab.setdefault(r["task"], {})[(r["method"], r["condition"])] = r
    known = ("fogpr", "fogpr_prev", "fogpr_fixed", "linear", "offline")
    others = sorted({k for v in tab.values() for (k, _) in v} - set(known))
    methods = [k for k in (*known, *others) if any((k, "clean") in v for v in tab.values())]
    head = ["task"] + [f"{k} {c}" for k in methods for c in ("clean", "noisy")]
    rows = []
    for task, v in tab.items():
        cells = []
        for k in methods:
            for c in ("clean", "noisy"):
                r = v.get((k, c))
                cells.append("—" if r is None else f"{r['successes']}/{r['n']}" + (
                    "" if r["ratio_median"] is None else f" ({r['ratio_median']:.3f})"))
        rows.append((task, *cells))
    resc = []
    for task, v in tab.items():
        for (k, c), r in sorted(v.items()):
            rc = r["rescues"]
            conv = "—" if r["steps_to_converge_median"] is None else f"{r['steps_to_converge_median']:.0f}"
            resc.append((task, k, c, conv, rc["n_invalid"], rc["n_nonfinite"], rc["n_query_clipped"],
                         rc["n_gated"], rc["n_saturated"], rc["gp_guard"] + rc["gp_skipped"], rc["sim_failed"],
                         rc.get("n_floored", "—"), rc.get("n_stall_explore", "—"),
                         rc.get("n_local", "—")))
    cond = ("clean = the camera alone, noisy = the camera + 10 % dropout in bursts of 5 frames"
            if "sensor" in m else "noisy = 1 mm noise + 10 % dropout in bursts of 5 frames")
    free = ", free-floating grippers (--no-robot)" if {r.get("robot") for r in d["rows"]} == {False} else ""
    return "\n".join([
        f"**Closed-loop success** ({name}.json), seeds {m['seeds']} ({seen}), "
        f"{m['steps']} steps{free}, k/n (median final/initial error); {cond}",
        _table(head, rows), "",
        "**Rescues** summed over the seeds (median steps to converge over successes)",
        _table(["task", "method", "cond", "conv", "invalid", "non-finite", "query clipped", "gated",
                "saturated", "GP guard+skip", "failed worlds", "floored", "stall explored",
                "local map"], resc)])


def oracle():
    d = _load("oracle_servo")
    if not d or not d.get("rows"):
        return ""
    m = d["meta"]
    rows = [(r["task"], f"{r['successes']}/{r['n']}", f"{r['ratio_median']:.3f}", f"{r['final_error_median']:.4f}",
             f"{r['best_error_median']:.4f}", f"{r['tol']:g}", f"{r['gripper_to_goal_mm_median']:.1f}",
             r["n_saturated"]) for r in d["rows"]]
    return "\n".join([
        f"**Finite-difference Jacobian oracle** (oracle_servo.json: the simulator's local Jacobian, damped "
        f"least squares, eta {m['eta']}, damping {m['damping']}, noise-free points), seeds {m['seeds']}, "
        f"{m['steps']} steps",
        _table(["task", "success", "final/initial", "final error", "best error", "tol", "grippers to goal mm",
                "speed cuts"], rows)])


if __name__ == "__main__":
    for part in (physics(), physics("physics_success_base"), physics("physics_success_free"),
                 physics("camera_success_base"),
                 physics("physics_success_tuning"), oracle(), gp(),
                 features(), controller(), sim()):
        if part:
            print(part, end="\n\n")
