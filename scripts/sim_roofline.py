"""Profile and roofline of the batched simulator step on this CPU (issue 12): what limits eager and compiled.

    OMP_NUM_THREADS=1 PYTHONPATH=src python scripts/sim_roofline.py --json roofline.json

(about 3-4 minutes on the 2-core CI VM with a warm Inductor cache: 8 compiled shapes plus 5 microkernels.)
``--skip-compiled`` runs the eager part only (~20 s); ``--sizes``/``--threads`` choose the compiled sweep.

Eager (``make_step(params)``, 1 torch thread):

* aten ops per control step, counted with a ``TorchDispatchMode`` (the ops the step itself calls,
  grouped by op; views such as ``select``/``slice``/``permute`` listed apart: no element work);
* the per-op floor of this CPU: the median time of typical element-wise ops (add, mul, addcmul, where,
  sqrt) on (3, N) float32 in inference mode, at N = ``--envs`` and at N = 16 (dispatch only), and of a view;
* lower bound per step = compute ops x floor + views x view floor, against the measured step at
  N = ``--envs`` and N = 16; and the op count that ``--target-eager`` env-steps/s would allow.

Compiled (``make_step(params, compiled=True)``):

* time per call at each ``--sizes`` for each ``--threads``, the fit t = a + b N (a: per-call fixed cost,
  b: per-env cost), and the same for the bare compiled graph (without ``make_step``'s Python around it);
* the Inductor C++ of the step (one shape): vector width, and per control step the vector operations of
  the fused loop by kind (mul, add/sub, min/max, sqrt, div, sin/cos, where), loads, stores and extra loops;
* this CPU's throughput for those kinds, from compiled microkernels (8 independent chains of 64
  dependent ops on 32 k float32, in L1/L2) -> the arithmetic lower bound per env-step (sum over kinds of
  count x cost / lanes), against the measured b; bytes in/out per env-step against the measured memory
  bandwidth; and what a and b would give ``--target-compiled`` env-steps/s at N = ``--envs``.

Timings are medians of ``--repeats`` batches; on a loaded machine they are not meaningful (the
report prints the load average). Prints a Markdown report; ``--json`` writes every number.
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import os
import platform
import re
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.utils._python_dispatch import TorchDispatchMode

from jugglerl.params import SimParams
from jugglerl.physics import sim
from jugglerl.physics.bench import Scenario

VIEW_OPS = {"select", "slice", "unsqueeze", "squeeze", "permute", "view", "unbind", "numpy_T", "t", "transpose",
            "split_with_sizes", "split", "expand", "as_strided", "alias", "detach", "_unsafe_view", "T"}
"""aten ops that only make a view (no element work)."""


def _median_time(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` batches of the seconds per call of ``fn`` (one warm-up batch)."""
    for _ in range(calls):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls)
    return statistics.median(times)


def _calls_for(seconds_per_call: float, budget: float = 0.05) -> int:
    return int(min(2000, max(3, budget / max(seconds_per_call, 1e-7))))


def _fit(ns: list[int], ts: list[float]) -> tuple[float, float]:
    """Least-squares t = a + b N weighted by 1/t (relative error), returns (a, b) in seconds."""
    w = [1.0 / t**2 for t in ts]
    sw = sum(w)
    sx = sum(wi * n for wi, n in zip(w, ns, strict=True))
    sy = sum(wi * t for wi, t in zip(w, ts, strict=True))
    sxx = sum(wi * n * n for wi, n in zip(w, ns, strict=True))
    sxy = sum(wi * n * t for wi, n, t in zip(w, ns, ts, strict=True))
    b = (sw * sxy - sx * sy) / (sw * sxx - sx * sx)
    return (sy - b * sx) / sw, b


class _CountOps(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.counts: collections.Counter[str] = collections.Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):  # noqa: ANN001 (torch's signature)
        self.counts[func.overloadpacket.__name__] += 1
        return func(*args, **(kwargs or {}))


def _scenario(params: SimParams, n: int) -> Scenario:
    return Scenario(params, n, torch.device("cpu"), torch.float32, seed=0)


def _step_time(fn: Callable, scen: Scenario, repeats: int) -> float:
    """Median seconds per control step of ``fn`` on ``scen``, timed as ``jugglerl bench`` does (batches of
    steps with the bench's random commands; envs whose ball fell away re-seeded between batches)."""
    dt, _ = scen.run(fn, 3)
    steps = _calls_for(dt / 3)
    scen.run(fn, steps)
    times = []
    for _ in range(repeats):
        scen.reseed()
        times.append(scen.run(fn, steps)[0] / steps)
    return statistics.median(times)


# ---------------------------------------------------------------------------------------------- eager


def eager_section(params: SimParams, n: int, repeats: int, target: float) -> dict:
    torch.set_num_threads(1)
    scen = _scenario(params, n)
    fn = sim.make_step(params)
    scen.run(fn, 10)
    count_steps = 25
    mode = _CountOps()
    with mode:
        _, contacts = scen.run(fn, count_steps)
    counts = {k: v / count_steps for k, v in mode.counts.most_common()}
    views = sum(v for k, v in counts.items() if k in VIEW_OPS)
    compute = sum(counts.values()) - views

    def op_floor(m: int) -> dict[str, float]:
        with torch.inference_mode():
            a, b = torch.rand(3, m), torch.rand(3, m)
            c = torch.rand(3, 1)
            mask = a > 0.5
            ops = {
                "add": lambda: a + b,
                "mul (x const (3,1))": lambda: a * c,
                "addcmul": lambda: torch.addcmul(a, b, c),
                "where": lambda: torch.where(mask, a, b),
                "sqrt": lambda: a.sqrt(),
                "select (view)": lambda: a[1],
            }
            return {name: _median_time(f, 2000, repeats) for name, f in ops.items()}

    floor_n, floor_16 = op_floor(n), op_floor(16)
    elementwise = [v for k, v in floor_n.items() if "view" not in k]
    per_op = min(elementwise)  # the cheapest element-wise op: a strict lower bound
    per_op_16 = min(v for k, v in floor_16.items() if "view" not in k)
    view = floor_n["select (view)"]
    t_n = _step_time(fn, scen, repeats)
    t_16 = _step_time(fn, _scenario(params, 16), repeats)
    budget = n / target
    return {
        "envs": n,
        "ops_per_step": sum(counts.values()),
        "contacts_per_env_step_while_counting": contacts / (n * count_steps),
        "compute_ops_per_step": compute,
        "view_ops_per_step": views,
        "ops_by_type": counts,
        "op_floor_s": {str(n): floor_n, "16": floor_16},
        "per_op_floor_s": per_op,
        "per_op_floor_16_s": per_op_16,
        "view_floor_s": view,
        "lower_bound_step_s": compute * per_op + views * view,
        "lower_bound_step_16_s": compute * per_op_16 + views * view,
        "step_s": t_n,
        "step_16_s": t_16,
        "env_steps_per_s": n / t_n,
        "target_env_steps_per_s": target,
        "target_step_s": budget,
        "compute_ops_for_target": (budget - views * view) / per_op,
        "compute_ops_for_target_measured_cost": budget / (t_n / compute),
    }


def print_eager(r: dict) -> None:
    n = r["envs"]
    us = 1e6
    print(f"## Eager step (1 thread, {n} envs)\n")
    print(f"aten ops per control step: **{r['ops_per_step']:.0f}** ({r['compute_ops_per_step']:.0f} compute, "
          f"{r['view_ops_per_step']:.0f} views), counted with a TorchDispatchMode over 25 bench steps "
          f"(the contact stage's gather adds ~20 ops per sub-step with a candidate; "
          f"{r['contacts_per_env_step_while_counting'] * 1000:.0f} contacts per 1000 env-steps here)\n")
    print("| op | per step |\n|---|---:|")
    for k, v in r["ops_by_type"].items():
        print(f"| {k}{' (view)' if k in VIEW_OPS else ''} | {v:.1f} |")
    print(f"\nPer-op floor (median of 2000 calls, inference mode, float32 (3, N)), µs:\n\n| op | N = {n} | N = 16 |"
          "\n|---|---:|---:|")
    for k in r["op_floor_s"][str(n)]:
        print(f"| {k} | {r['op_floor_s'][str(n)][k] * us:.2f} | {r['op_floor_s']['16'][k] * us:.2f} |")
    print(f"\n| | N = {n} | N = 16 |\n|---|---:|---:|")
    print(f"| lower bound = compute ops x element-wise floor + views x view floor, ms | "
          f"{r['lower_bound_step_s'] * 1e3:.2f} | {r['lower_bound_step_16_s'] * 1e3:.2f} |")
    print(f"| measured step, ms | {r['step_s'] * 1e3:.2f} | {r['step_16_s'] * 1e3:.2f} |")
    print(f"| measured / lower bound | {r['step_s'] / r['lower_bound_step_s']:.2f} | "
          f"{r['step_16_s'] / r['lower_bound_step_16_s']:.2f} |")
    print(f"| M env-steps/s | {r['env_steps_per_s'] / 1e6:.2f} | {16 / r['step_16_s'] / 1e6:.3f} |")
    print(f"\n{r['target_env_steps_per_s'] / 1e6:g} M env-steps/s at {n} envs = {r['target_step_s'] * 1e3:.2f} ms per "
          f"step: at the floor ({r['per_op_floor_s'] * us:.2f} µs per op, the cheapest above; views kept) "
          f"that allows at most "
          f"**{r['compute_ops_for_target']:.0f}** compute ops per step (now {r['compute_ops_per_step']:.0f}); at the "
          f"measured mean cost per op ({r['step_s'] / r['compute_ops_per_step'] * us:.2f} µs incl. views and Python) "
          f"**{r['compute_ops_for_target_measured_cost']:.0f}**.\n")


# ------------------------------------------------------------------------------------------- compiled


class _CaptureOutputCode(logging.Handler):
    """Collects the paths Inductor logs as 'Output code written to: ...' (and silences the code dump)."""

    def __init__(self) -> None:
        super().__init__()
        self.paths: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        if msg.startswith("Output code written to:"):
            self.paths.append(msg.split(":", 1)[1].strip())


def _compiled_times(params: SimParams, sizes: list[int], threads: int, repeats: int,
                    capture_at: int | None) -> tuple[list[dict], str | None]:
    torch.set_num_threads(threads)
    # Dynamo caches graphs per code object and make_step keeps only tensor guards, so a graph compiled
    # for another thread count would be reused: start from empty caches
    torch._dynamo.reset()
    sim._COMPILED.clear()
    rows_out, code_path = [], None
    for n in sizes:
        scen = _scenario(params, n)
        fn = sim.make_step(params, compiled=True)
        handler, quiet = None, ("torch._inductor.codecache", "torch._inductor.graph")
        if n == capture_at:
            torch._logging.set_logs(output_code=True)
            handler = _CaptureOutputCode()
            for name in quiet:  # catch the path, keep the code dump off stderr
                logging.getLogger(name).addHandler(handler)
                logging.getLogger(name).propagate = False
        t0 = time.perf_counter()
        fn(scen.state, scen.commands[0])
        first = time.perf_counter() - t0
        if handler is not None:
            for name in quiet:
                logging.getLogger(name).removeHandler(handler)
                logging.getLogger(name).propagate = True
            torch._logging.set_logs()
            code_path = handler.paths[-1] if handler.paths else None
        t = _step_time(fn, scen, repeats)
        key = (params, n, "cpu", torch.float32, threads)
        graph = sim._COMPILED[key]
        rows, per_env = sim._state_rows(scen.state)
        cmd = sim._rows(scen.commands[0])
        t_bare = _median_time(lambda graph=graph, rows=rows, per_env=per_env, cmd=cmd: graph(rows, per_env, cmd),
                              _calls_for(t), repeats)
        t_noguard = None
        if hasattr(torch.compiler, "set_stance"):
            with torch.compiler.set_stance("default", skip_guard_eval_unsafe=True):
                t_noguard = _median_time(
                    lambda graph=graph, rows=rows, per_env=per_env, cmd=cmd: graph(rows, per_env, cmd),
                    _calls_for(t), repeats)
        rows_out.append({"envs": n, "threads": threads, "step_s": t, "graph_s": t_bare,
                         "graph_skip_guards_s": t_noguard, "first_call_s": first, "env_steps_per_s": n / t})
    return rows_out, code_path


def analyse_code(path: str | None) -> dict | None:
    """Vector operations of the fused step loop in Inductor's C++ (per control step, per vector of lanes)."""
    if path is None or not Path(path).exists():
        return None
    src = Path(path).read_text()
    kernels = [m.start() for m in re.finditer(r'extern "C"\s+void\s+cpp_fused', src)]
    if not kernels:
        return None
    body_src = src[kernels[-1]:]
    loops = re.split(r"for\(int64_t x0=", body_src)[1:]
    lanes = None
    stats = []
    for loop in loops:
        step = re.search(r"x0\+=static_cast<int64_t>\((\d+)L\)", loop)
        bound = re.search(r"x0<static_cast<int64_t>\((\d+)L\)", loop)
        body = loop.split("\n        }\n    }")[0]
        exprs = re.findall(r"auto tmp\d+ = (.*);", body)
        stats.append({"bound": int(bound.group(1)) if bound else None, "step": int(step.group(1)) if step else None,
                      "exprs": exprs, "stores": len(re.findall(r"\.store\(", body)),
                      "loads": len(re.findall(r"loadu\(", body))})
    main = max(stats, key=lambda s: len(s["exprs"]))
    lanes = main["step"]
    kinds: collections.Counter[str] = collections.Counter()
    patterns = [
        ("sin/cos/exp", r"\.(sin|cos|exp|tan|log)\(\)"), ("sqrt/rsqrt", r"\.(sqrt|rsqrt)\(\)"),
        ("div/reciprocal", r" / |\.reciprocal\(\)"), ("where (blendv)", r"blendv"), ("compare", r"VecMask"),
        ("min/max/abs", r"maximum|minimum|clamp|\.abs\(\)"), ("mul", r"^tmp\d+ \* tmp\d+$"),
        ("add/sub/neg", r"^tmp\d+ [+-] tmp\d+$|\.neg\(\)"), ("fma", r"fmadd|fmsub"),
        ("load", r"loadu"), ("constant", r"static_cast<float>|^at::vec::Vectorized<float>\(tmp\d+\)$"),
    ]
    for e in main["exprs"]:
        for name, pat in patterns:
            if re.search(pat, e):
                kinds[name] += 1
                break
        else:
            kinds["other"] += 1
    extra = [s for s in stats if s is not main]
    extra_bytes_per_env = sum(4 * (s["loads"] + s["stores"]) * (s["bound"] or 0) for s in extra)
    return {"path": path, "lanes": lanes, "loops": len(stats), "main_loop_exprs": len(main["exprs"]),
            "main_loop_loads": main["loads"], "main_loop_stores": main["stores"], "kinds": dict(kinds.most_common()),
            "extra_loops": [{"bound": s["bound"], "loads": s["loads"], "stores": s["stores"]} for s in extra],
            "_extra_bytes_total": extra_bytes_per_env}


def microkernels(repeats: int, m: int = 32768) -> dict[str, float]:
    """Seconds per vector-lane operation of each kind (compiled, 1 thread, 8 chains x 64 ops, m elements)."""
    torch.set_num_threads(1)
    chains, length = 8, 64

    def make(step: Callable[[torch.Tensor, torch.Tensor, int, int], torch.Tensor], ops_per_step: int):
        def f(x: torch.Tensor) -> torch.Tensor:
            ys = [x + 0.01 * (i + 1) for i in range(chains)]
            for k in range(length):
                ys = [step(y, x, i, k) for i, y in enumerate(ys)]
            out = ys[0]
            for y in ys[1:]:
                out = out + y
            return out
        return f, chains * length * ops_per_step

    kinds = {
        "mul": make(lambda y, x, i, k: y * (1.0 + 1e-7 * (i * 64 + k + 1)), 1),
        "add/sub/neg": make(lambda y, x, i, k: y + 1e-7 * (i * 64 + k + 1), 1),
        "sqrt/rsqrt": make(lambda y, x, i, k: (y + 1e-3 * (i + k + 1)).sqrt(), 2),
        "div/reciprocal": make(lambda y, x, i, k: (1.0 + 1e-3 * (i + k)) / (y + 1.0), 2),
        "sin/cos/exp": make(lambda y, x, i, k: torch.sin(y + 1e-3 * (i + k)), 2),
        # the mask from the input, not the chain (a chain value used twice per step would make Inductor
        # inline an exponential expression)
        "where (blendv)": make(lambda y, x, i, k: torch.where(x > 0.5 + 1e-3 * (i + k), y, 0.5) + 1e-3, 3),
        "min/max/abs": make(lambda y, x, i, k: torch.clamp(y + 1e-3 * (i + k), -2.0, 2.0 + 1e-3 * k), 3),
    }
    x = torch.rand(m)
    out = {}
    for name, (f, ops) in kinds.items():
        options = {**sim.COMPILE_OPTIONS_CPU, "max_fusion_size": 4096}  # the step's options (FMA contraction)
        g = torch.compile(f, dynamic=False, fullgraph=True, options=options)
        g(x)
        t = _median_time(lambda g=g: g(x), _calls_for(1e-3, 0.05), repeats)
        out[name] = t / (m * ops)
    # a composite op's cost is split over its parts: subtract the extra add/mul of the chain step
    simple = out["add/sub/neg"]
    out["sqrt/rsqrt"] = max(2 * out["sqrt/rsqrt"] - simple, simple)
    out["div/reciprocal"] = max(2 * out["div/reciprocal"] - simple, simple)
    out["sin/cos/exp"] = max(2 * out["sin/cos/exp"] - simple, simple)
    out["where (blendv)"] = max((3 * out["where (blendv)"] - simple) / 2, simple)  # compare + blendv
    out["min/max/abs"] = max((3 * out["min/max/abs"] - simple) / 2, simple)
    out["compare"] = out["where (blendv)"]
    out["load"] = out["constant"] = out["other"] = simple
    return out


def memory_bandwidth(repeats: int) -> dict[str, float]:
    """Copy bandwidth (bytes read + written per second), 1 thread, for a 2 MB and a 256 MB buffer."""
    torch.set_num_threads(1)
    out = {}
    for label, size in (("2MB", 2 << 20), ("256MB", 256 << 20)):
        a = torch.rand(size // 4)
        b = torch.empty_like(a)
        t = _median_time(lambda a=a, b=b: b.copy_(a), max(3, (32 << 20) // size * 10), repeats)
        out[label] = 2 * size / t
    return out


def compiled_section(params: SimParams, n: int, sizes: list[int], threads: list[int], repeats: int,
                     target: float) -> dict:
    results, code_path = [], None
    for th in threads:
        rows, path = _compiled_times(params, sizes, th, repeats, n if th == threads[0] else None)
        results += rows
        code_path = code_path or path
    fits = {}
    for th in threads:
        rs = [r for r in results if r["threads"] == th]
        a, b = _fit([r["envs"] for r in rs], [r["step_s"] for r in rs])
        ga, gb = _fit([r["envs"] for r in rs], [r["graph_s"] for r in rs])
        fits[str(th)] = {"a_s": a, "b_s": b, "graph_a_s": ga, "graph_b_s": gb}
    code = analyse_code(code_path)
    cost = microkernels(repeats)
    bw = memory_bandwidth(repeats)
    roof = None
    if code is not None:
        lanes = code["lanes"]
        per_env = {k: v * cost.get(k, cost["add/sub/neg"]) for k, v in code["kinds"].items()}
        # bytes per env-step: the fused loop's loads and stores, plus the extra copy loops
        bytes_env = 4 * (code["main_loop_loads"] + code["main_loop_stores"]) + code["_extra_bytes_total"] / n
        roof = {"arith_s_per_env": sum(per_env.values()), "arith_by_kind_s_per_env": per_env,
                "bytes_per_env": bytes_env, "mem_s_per_env_dram": bytes_env / bw["256MB"],
                "mem_s_per_env_cache": bytes_env / bw["2MB"], "lanes": lanes}
    budget = n / target
    return {"sizes": sizes, "threads": threads, "times": results, "fits": fits, "code": code,
            "op_cost_s": cost, "bandwidth_bytes_per_s": bw, "roofline": roof, "target_env_steps_per_s": target,
            "target_call_s": budget, "envs": n}


def print_compiled(r: dict) -> None:
    us, ns = 1e6, 1e9
    n = r["envs"]
    print("## Compiled step\n")
    print("Time per call (median), `make_step(compiled=True)` and the bare compiled graph (no `make_step` Python):\n")
    print("| threads | envs | µs per call | graph µs | graph, guards skipped µs | M env-steps/s | first call s |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for t in r["times"]:
        ng = "" if t["graph_skip_guards_s"] is None else f"{t['graph_skip_guards_s'] * us:.1f}"
        print(f"| {t['threads']} | {t['envs']} | {t['step_s'] * us:.1f} | {t['graph_s'] * us:.1f} | {ng} | "
              f"{t['env_steps_per_s'] / 1e6:.2f} | {t['first_call_s']:.1f} |")
    print("\nFit t = a + b N (weighted by 1/t):\n\n| threads | a µs | b ns/env | graph a µs | graph b ns/env | "
          f"t({n}) µs | M env-steps/s at {n} |\n|---:|---:|---:|---:|---:|---:|---:|")
    for th, f in r["fits"].items():
        t = f["a_s"] + f["b_s"] * n
        print(f"| {th} | {f['a_s'] * us:.1f} | {f['b_s'] * ns:.1f} | {f['graph_a_s'] * us:.1f} | "
              f"{f['graph_b_s'] * ns:.1f} | {t * us:.1f} | {n / t / 1e6:.2f} |")
    code = r["code"]
    if code is None:
        print("\n(Inductor output code not found: the roofline is skipped.)\n")
        return
    print(f"\nInductor C++ (`{Path(code['path']).name}`): {code['loops']} loops; the fused step loop has "
          f"{code['main_loop_exprs']} vector expressions per control step on {code['lanes']} lanes, "
          f"{code['main_loop_loads']} loads, {code['main_loop_stores']} stores; other loops: "
          + (", ".join(f"{e['bound']} elements ({e['loads']} load, {e['stores']} store)" for e in code["extra_loops"])
             or "none") + ".\n")
    roof, cost = r["roofline"], r["op_cost_s"]
    lanes = code["lanes"]
    print("| kind | vector ops per control step | measured ns per vector op (1 thread) | ns per env-step |")
    print("|---|---:|---:|---:|")
    for k, v in code["kinds"].items():
        c = cost.get(k, cost["add/sub/neg"])
        print(f"| {k} | {v} | {c * lanes * ns:.2f} | {roof['arith_by_kind_s_per_env'][k] * ns:.1f} |")
    bw = r["bandwidth_bytes_per_s"]
    f1 = r["fits"].get("1")
    print(f"\nArithmetic lower bound: **{roof['arith_s_per_env'] * ns:.1f} ns per env-step** on one core"
          + (f" (measured b = {f1['b_s'] * ns:.1f} ns, {f1['b_s'] / roof['arith_s_per_env']:.2f}x)" if f1 else "")
          + f". Memory: {roof['bytes_per_env']:.0f} B per env-step; copy bandwidth {bw['2MB'] / 1e9:.1f} GB/s "
          f"(2 MB) / {bw['256MB'] / 1e9:.1f} GB/s (256 MB) -> {roof['mem_s_per_env_cache'] * ns:.1f} / "
          f"{roof['mem_s_per_env_dram'] * ns:.1f} ns per env-step.\n")
    budget = r["target_call_s"]
    print(f"{r['target_env_steps_per_s'] / 1e6:g} M env-steps/s at {n} envs = {budget * us:.0f} µs per call:")
    for th, f in r["fits"].items():
        th_i = int(th)
        floor = roof["arith_s_per_env"] / th_i
        print(f"- {th} thread(s): measured a = {f['a_s'] * us:.0f} µs + b N = {f['b_s'] * n * us:.0f} µs; "
              f"with this a, b must be <= {(budget - f['a_s']) / n * ns:.1f} ns/env (now {f['b_s'] * ns:.1f}); "
              f"at the arithmetic floor ({floor * ns:.1f} ns/env on {th_i} core(s)) a must be <= "
              f"{(budget - floor * n) * us:.0f} µs.")
    print()


# ------------------------------------------------------------------------------------------------ main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=4096, help="N of the targets (default 4096)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[16, 1024, 4096, 16384], help="compiled sweep N")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch threads of the compiled sweep")
    ap.add_argument("--repeats", type=int, default=7, help="timed batches per measurement (median)")
    ap.add_argument("--target-eager", type=float, default=1.5e6, help="env-steps/s (default 1.5e6)")
    ap.add_argument("--target-compiled", type=float, default=10e6, help="env-steps/s (default 1e7)")
    ap.add_argument("--skip-compiled", action="store_true", help="eager part only")
    ap.add_argument("--json", type=Path, help="write every number here")
    args = ap.parse_args()
    if args.envs not in args.sizes:
        args.sizes = sorted({*args.sizes, args.envs})
    params = SimParams()
    t0 = time.perf_counter()
    machine = {"cpu": _cpu_name(), "cores": os.cpu_count(), "torch": torch.__version__,
               "python": platform.python_version(), "load_avg_start": os.getloadavg()}
    print(f"# Simulator roofline\n\nMachine: {machine['cpu']}, {machine['cores']} cores, torch {machine['torch']}, "
          f"Python {machine['python']}; load average at start {machine['load_avg_start'][0]:.2f}; float32.\n")
    out: dict = {"machine": machine}
    out["eager"] = eager_section(params, args.envs, args.repeats, args.target_eager)
    print_eager(out["eager"])
    if not args.skip_compiled:
        out["compiled"] = compiled_section(params, args.envs, args.sizes, args.threads, args.repeats,
                                           args.target_compiled)
        print_compiled(out["compiled"])
    machine["load_avg_end"] = os.getloadavg()
    machine["wall_s"] = time.perf_counter() - t0
    print(f"(load average at end {machine['load_avg_end'][0]:.2f}; {machine['wall_s']:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=str))


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                flags = Path("/proc/cpuinfo").read_text()
                isa = "AVX-512" if " avx512f" in flags else "AVX2" if " avx2" in flags else "no AVX2"
                return f"{name} ({isa})"
    except OSError:
        pass
    return platform.processor() or platform.machine()


if __name__ == "__main__":
    main()
