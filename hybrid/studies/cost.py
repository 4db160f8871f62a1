"""``hybrid study cost CASE --vary KEY=v1,v2,... [--vary ...]``: accuracy versus cost.

Every combination of the ``--vary`` values (the full grid; knobs not varied keep their
defaults, ``--fix KEY=V`` sets one) is run in its own child process
(``python -m hybrid.studies.cost_cases``), so that the wall time and the peak memory are the
run's own: wall clock around the child (interpreter start, imports and the run), peak
resident memory the child's own ``VmHWM`` (read just before it exits; a high-water mark of
the exec'd process only), and, as a check, its resource usage from ``os.wait4``
(``ru_maxrss_bytes``: Linux keeps the high-water mark across the exec, so it is at least
the parent's resident set at the fork — 1.8 GB under a long pytest run — and is not the
run's memory when the parent is larger). Per run: the knob values, the errors against the analytic value,
or against the finest run of the grid (``reference: finest``, for figures without a
formula: the finest run is the one finest in every ordered knob; its own errors are 0 by
construction and it is flagged), wall time, peak memory.

Outputs (``--output DIR``, a fresh numbered folder if DIR exists): ``cost.json`` (the
summary, schema below), ``cost.txt`` (the table) and ``cost.png`` (Pareto plot: each error
against wall time, log-log, the non-dominated runs joined). Cases and their knobs:
hybrid.studies.cost_cases.

Schema ``hybrid.study.cost/1``: ``{schema, case, description, reference, headline,
varied: {key: [values]}, fixed: {key: value}, runs: [{knobs, errors: {key: value|null},
errors_reference: {key: "analytic"|"finest"}, figures, wall_s, wall_s_repeats,
child_wall_s, peak_rss_bytes, vm_hwm_bytes, ru_maxrss_bytes, finest, returncode, error}],
finest_run,
pareto: [run indices], warmup, wall_s, files}``.

Wall times: the first run that needs a kernel variant compiles it (numba's cache, FFCx's
forms; e.g. the threaded kernels above a size): ``--warmup`` runs the first point once
uncounted, ``--repeat N`` keeps the fastest of N runs of each point.
"""
from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mca.errors import InputError

SCHEMA = "hybrid.study.cost/1"


def parse_vary(items, case) -> dict:
    """``["KEY=v1,v2", ...]`` -> {key: [parsed values]} (order kept, a key once)."""
    out = {}
    for text in items or []:
        if "=" not in text:
            raise InputError(f"--vary: expected KEY=v1,v2,..., got {text!r}")
        key, vals = (s.strip() for s in text.split("=", 1))
        knob = _knob(case, key, "--vary")
        if key in out:
            raise InputError(f"--vary: {key} given twice")
        parts = [v.strip() for v in vals.split(",") if v.strip()]
        if not parts:
            raise InputError(f"--vary {key}: no values")
        try:
            out[key] = [knob.parse(v) for v in parts]
        except InputError as exc:
            raise InputError(f"--vary {key}: {exc}") from None
    return out


def parse_fix(items, case) -> dict:
    out = {}
    for text in items or []:
        if "=" not in text:
            raise InputError(f"--fix: expected KEY=VALUE, got {text!r}")
        key, val = (s.strip() for s in text.split("=", 1))
        knob = _knob(case, key, "--fix")
        try:
            out[key] = knob.parse(val)
        except InputError as exc:
            raise InputError(f"--fix {key}: {exc}") from None
    return out


def _knob(case, key, flag):
    if key not in case.knobs:
        raise InputError(f"{flag}: case {case.name} has no knob {key!r} "
                         f"(knobs: {', '.join(case.knobs)})")
    return case.knobs[key]


def grid(case, varied: dict, fixed: dict) -> list[dict]:
    """The knob dicts of the full grid of ``varied`` over the defaults and ``fixed``."""
    base = {k: kn.default for k, kn in case.knobs.items()}
    base.update(fixed)
    keys = list(varied)
    return [{**base, **dict(zip(keys, combo))} for combo in itertools.product(*(varied[k] for k in keys))]


def run_child(case_name: str, knobs: dict, timeout: float | None = None) -> dict:
    """One run in a child process: its result plus wall_s (around the child), peak_rss_bytes
    (the child's VmHWM; its ru_maxrss via os.wait4 when the child died before reporting),
    ru_maxrss_bytes, returncode and, on failure, the child's last stderr lines."""
    cmd = [sys.executable, "-m", "hybrid.studies.cost_cases", case_name, json.dumps(knobs)]
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    with tempfile.TemporaryFile("w+") as err, tempfile.TemporaryFile("w+") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, env=env)
        deadline = None if timeout is None else t0 + timeout
        try:
            while True:
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG if deadline else 0)
                if pid:
                    break
                if time.perf_counter() > deadline:
                    proc.kill()
                    pid, status, usage = os.wait4(proc.pid, 0)
                    break
                time.sleep(0.05)
        except BaseException:        # Ctrl-C in the study: the run does not outlive it
            proc.kill()
            os.wait4(proc.pid, 0)
            proc.returncode = -9
            raise
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)    # reaped here, not by Popen
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    from hybrid.studies.cost_cases import MARKER
    res = {"returncode": proc.returncode, "wall_s": wall,
           "peak_rss_bytes": int(usage.ru_maxrss) * 1024,
           "ru_maxrss_bytes": int(usage.ru_maxrss) * 1024, "error": None}
    line = next((ln for ln in reversed(stdout.splitlines()) if ln.startswith(MARKER)), None)
    if proc.returncode != 0 or line is None:
        tail = "\n".join(stderr.strip().splitlines()[-5:])
        res.update(errors={}, figures={}, child_wall_s=None, vm_hwm_bytes=None,
                   error=f"exit {proc.returncode}: {tail}" if tail else f"exit {proc.returncode}")
        return res
    res.update(json.loads(line[len(MARKER):]))
    res["peak_rss_bytes"] = res["vm_hwm_bytes"] or res["ru_maxrss_bytes"]
    return res


def finest_index(case, runs) -> int | None:
    """The run finest in every ordered knob (None if the grid has no such run, or if several
    runs are finest in every ordered knob and differ in an unordered one)."""
    ordered = [k for k, kn in case.knobs.items() if kn.finer]
    best = None
    for i, r in enumerate(runs):
        if r["error"]:
            continue
        if best is None:
            best = i
            continue
        b = runs[best]["knobs"]
        if all(case.knobs[k].finer * (r["knobs"][k] - b[k]) >= 0 for k in ordered):
            best = i
    if best is None:
        return None
    b = runs[best]["knobs"]
    ok = all(all(case.knobs[k].finer * (b[k] - r["knobs"][k]) >= 0 for k in ordered)
             for r in runs if not r["error"])
    # a tie in every ordered knob between runs that differ elsewhere: no single finest
    ties = [r for r in runs if not r["error"] and all(r["knobs"][k] == b[k] for k in ordered)]
    return best if ok and len(ties) == 1 else None


def add_finest_errors(case, runs) -> int | None:
    """Errors of ``case.finest_errors`` against the finest run; returns its index."""
    idx = finest_index(case, runs) if case.finest_errors else None
    for i, r in enumerate(runs):
        r["finest"] = i == idx
        r["errors_reference"] = {k: "analytic" for k in r["errors"]}
        for key, (fig, relative) in case.finest_errors.items():
            r["errors_reference"][key] = "finest"
            ref = None if idx is None else runs[idx]["figures"].get(fig)
            val = r["figures"].get(fig)
            if ref is None or val is None:
                r["errors"][key] = None
            else:
                r["errors"][key] = val / ref - 1.0 if relative else val - ref
    return idx


def pareto(runs, key: str) -> list[int]:
    """Indices of the runs not dominated in (wall time, |error key|), by wall time."""
    pts = [(r["wall_s"], abs(r["errors"][key]), i) for i, r in enumerate(runs)
           if r["errors"].get(key) is not None]
    pts.sort()
    front, best = [], math.inf
    for w, e, i in pts:
        if e < best:
            front.append(i)
            best = e
    return front


def run_study(case_name: str, varied: dict, fixed=None, timeout=None, warmup=False,
              progress=None, repeat: int = 1) -> dict:
    """All runs of the grid, errors and the Pareto front of the headline error. With
    ``repeat`` > 1 each point runs that many times: the fastest run's figures and wall time
    are kept (``wall_s_repeats`` lists all), the peak memory is the largest."""
    from hybrid.studies.cost_cases import CASES
    case = CASES[case_name]
    fixed = fixed or {}
    t0 = time.perf_counter()
    knob_sets = grid(case, varied, fixed)
    warm = None
    if warmup and knob_sets:     # compile caches (numba, FFCx) filled, result not counted
        warm = run_child(case_name, knob_sets[0], timeout)
        warm = {"knobs": knob_sets[0], "wall_s": warm["wall_s"], "error": warm["error"]}
    runs = []
    for n, knobs in enumerate(knob_sets):
        tries = [run_child(case_name, knobs, timeout) for _ in range(max(1, int(repeat)))]
        good = [t for t in tries if not t["error"]]
        r = dict(min(good, key=lambda t: t["wall_s"]) if good else tries[0])
        r["wall_s_repeats"] = [t["wall_s"] for t in tries]
        r["peak_rss_bytes"] = max(t["peak_rss_bytes"] for t in tries)
        r = {"knobs": knobs, **r}
        runs.append(r)
        if progress:
            progress(n, len(knob_sets), r)
    finest = add_finest_errors(case, runs)
    out = {"schema": SCHEMA, "case": case_name, "description": case.description,
           "reference": case.reference, "headline": case.headline,
           "varied": varied, "fixed": {k: v for k, v in knob_sets[0].items() if k not in varied},
           "runs": runs, "finest_run": finest,
           "pareto": pareto(runs, case.headline), "warmup": warm,
           "wall_s": time.perf_counter() - t0}
    if case.finest_errors and finest is None:
        out["note"] = "no run is finest in every ordered knob: errors against the finest run are null"
    return out


# ------------------------------------------------------------------------------ output
def _fmt_knob(v):
    return f"{v:g}" if isinstance(v, float) else str(v)


def _fmt_err(v):
    return "-" if v is None else f"{v:+.3e}"


def format_table(result: dict) -> str:
    runs = result["runs"]
    keys = list(result["varied"]) or ["(defaults)"]
    err_keys = []
    for r in runs:
        for k in r["errors"]:
            if k not in err_keys:
                err_keys.append(k)
    cols = _columns(result)
    head = keys + err_keys + [c[1] for c in cols] + ["wall s", "peak MB", "note"]
    rows = []
    for i, r in enumerate(runs):
        note = []
        if r.get("finest"):
            note.append("reference: finest")
        if i in result["pareto"]:
            note.append("pareto")
        if r["error"]:
            note.append("FAILED: " + r["error"].splitlines()[-1][:80])
        rows.append([_fmt_knob(r["knobs"][k]) if k in r["knobs"] else "" for k in keys]
                    + [_fmt_err(r["errors"].get(k)) for k in err_keys]
                    + [_fmt_fig(r["figures"].get(c[0]), c[2]) for c in cols]
                    + [f"{r['wall_s']:.1f}", f"{r['peak_rss_bytes'] / 2**20:.0f}", ", ".join(note)])
    widths = [max(len(h), *(len(row[j]) for row in rows)) for j, h in enumerate(head)]
    lines = [f"== cost {result['case']}: {result['description']}",
             f"   fixed: {', '.join(f'{k}={_fmt_knob(v)}' for k, v in result['fixed'].items()) or '-'}",
             "  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    lines.append(f"wall {result['wall_s']:.1f} s (runs one after another; errors relative, "
                 f"signed; headline {result['headline']})")
    return "\n".join(lines)


def _columns(result):
    from hybrid.studies.cost_cases import CASES
    case = CASES.get(result["case"])
    return case.columns if case else ()


def _fmt_fig(v, scale):
    if v is None:
        return "—"
    return f"{v * scale:.4g}" if isinstance(v, float) else str(v)


def format_markdown(result: dict) -> str:
    """The table as Markdown (the README's): varied knobs, errors in %, wall s, peak MB."""
    runs = result["runs"]
    keys = list(result["varied"])
    err_keys = []
    for r in runs:
        err_keys += [k for k in r["errors"] if k not in err_keys]
    finest = {k for r in runs for k, v in r.get("errors_reference", {}).items() if v == "finest"}
    head = keys + [k.replace("_", " ") + (" (vs finest)" if k in finest and "finest" not in k else "")
                   for k in err_keys]
    cols = _columns(result)
    head += [c[1] for c in cols] + ["wall (s)", "peak RSS (MB)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        errs = ["—" if r["errors"].get(k) is None else f"{100 * r['errors'][k]:+.2f} %".replace("-", "−")
                for k in err_keys]
        if r.get("finest"):
            errs = [e if k not in finest else "reference: finest" for e, k in zip(errs, err_keys)]
        if r["error"]:
            errs = ["failed"] * len(err_keys)
        lines.append("| " + " | ".join([_fmt_knob(r["knobs"][k]) for k in keys] + errs
                                       + [_fmt_fig(r["figures"].get(c[0]), c[2]) for c in cols]
                                       + [f"{r['wall_s']:.1f}", f"{r['peak_rss_bytes'] / 2**20:.0f}"]) + " |")
    return "\n".join(lines)


def plot_pareto(path, result: dict):
    """One panel per error key: |error| against wall time (log-log), one series per value of
    the other varied knobs along the last one, the Pareto front in grey."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    from hybrid.results.folder import atomic_write
    runs = result["runs"]
    keys = []
    for r in runs:
        keys += [k for k, v in r["errors"].items() if k not in keys and v is not None and v != 0]
    keys = keys or [result["headline"]]
    ncol = min(3, len(keys))
    nrow = math.ceil(len(keys) / ncol)
    fig = Figure(figsize=(4.2 * ncol, 3.6 * nrow), dpi=100)
    FigureCanvasAgg(fig)
    varied = list(result["varied"])
    for j, key in enumerate(keys):
        ax = fig.add_subplot(nrow, ncol, j + 1)
        pts = [(r["wall_s"], abs(r["errors"][key]), r) for r in runs
               if r["errors"].get(key) not in (None, 0)]
        if pts:
            groups = {}          # one series per value of the other knobs, along the last
            for p in pts:
                groups.setdefault(tuple(_fmt_knob(p[2]["knobs"][k]) for k in varied[:-1]), []).append(p)
            for g, members in groups.items():
                ax.loglog([p[0] for p in members], [p[1] for p in members], "o:", lw=0.8,
                          label=",".join(g) or None)
            if len(groups) > 1:
                ax.legend(fontsize=6, title=",".join(varied[:-1]), title_fontsize=6)
            for w, e, r in pts:
                ax.annotate(",".join(_fmt_knob(r["knobs"][k]) for k in varied), (w, e),
                            fontsize=6, xytext=(3, 3), textcoords="offset points")
            front = [pts_i for pts_i in pts if runs.index(pts_i[2]) in pareto(runs, key)]
            front.sort(key=lambda p: p[0])
            ax.loglog([p[0] for p in front], [p[1] for p in front], "-", color="k", lw=1.2,
                      alpha=0.5)
        ref = {r.get("errors_reference", {}).get(key) for r in runs} - {None}
        tag = " (vs finest)" if "finest" in ref and "finest" not in key else ""
        ax.set_title(f"{key}{tag}", fontsize=8)
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("|relative error|")
    fig.suptitle(f"cost {result['case']}: {', '.join(varied)}", fontsize=9)
    fig.tight_layout()
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, format="png"))


def write_outputs(directory, result: dict) -> list[str]:
    from hybrid.results.folder import atomic_write, results_folder
    folder = results_folder(Path(directory))
    folder.mkdir(parents=True, exist_ok=True)
    png = plot_pareto(folder / "cost.png", result)
    txt = atomic_write(folder / "cost.txt", lambda tmp: tmp.write_text(format_table(result) + "\n"))
    files = [str(folder / "cost.json"), str(txt), str(png)]
    atomic_write(folder / "cost.json",
                 lambda tmp: tmp.write_text(json.dumps({**result, "files": files}, indent=1)))
    return files


# --------------------------------------------------------------------------------- CLI
def register(sub) -> None:
    import argparse

    from hybrid.studies.cost_cases import CASES
    knob_help = "; ".join(f"{n}: {', '.join(c.knobs)}" for n, c in CASES.items())
    p = sub.add_parser("cost", help="accuracy versus wall time and memory for the knobs of a case",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("case", choices=list(CASES), metavar="CASE", help=", ".join(CASES))
    p.add_argument("--vary", action="append", default=[], metavar="KEY=v1,v2,..",
                   help=f"values of one knob (repeatable: the full grid). Knobs: {knob_help}")
    p.add_argument("--fix", action="append", default=[], metavar="KEY=V",
                   help="a knob held at V instead of its default (repeatable)")
    p.add_argument("--warmup", action="store_true",
                   help="run the first grid point once before the grid (compile caches), not counted")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="run each point N times; the fastest wall time is kept (all are listed)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="kill a run after S seconds (it is reported as failed)")
    p.add_argument("--json", action="store_true", help="print the summary JSON")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--output", metavar="DIR", help="write cost.json, cost.txt and cost.png here "
                   "(a fresh numbered folder if DIR exists)")
    p.set_defaults(func=run)


def run(args) -> int:
    from hybrid.studies.cost_cases import CASES
    case = CASES[args.case]
    varied = parse_vary(args.vary, case)
    fixed = parse_fix(args.fix, case)
    both = set(varied) & set(fixed)
    if both:
        raise InputError(f"--fix and --vary both set {', '.join(sorted(both))}")

    def progress(n, total, r):
        if not args.json:
            state = (f"failed ({r['error'].splitlines()[-1]})" if r["error"]
                     else f"{r['wall_s']:.1f} s")
            print(f"  run {n + 1}/{total} {r['knobs']}: {state}", file=sys.stderr, flush=True)

    if args.repeat < 1:
        raise InputError(f"--repeat: at least 1, got {args.repeat}")
    result = run_study(args.case, varied, fixed, args.timeout, args.warmup, progress, args.repeat)
    if args.output:
        result["files"] = write_outputs(args.output, result)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_markdown(result) if args.markdown else format_table(result))
        for f in result.get("files", []):
            print(f"  {f}")
    return 1 if any(r["error"] for r in result["runs"]) else 0
