"""``python -m benchmarks [--smoke] [--out DIR] [--only TOPIC,...] [--reps R]``.

Runs every topic of :data:`benchmarks.TOPICS` in this one process, prints a Markdown table
(ratios measured side by side in this run, medians of ``--reps`` interleaved repetitions,
with the absolute times) and writes ``DIR/benchmarks.json`` (machine description, load
average, every row with its raw times). ``--smoke``: tiny sizes, under a minute (CI).
"""

from __future__ import annotations

import argparse
import importlib
import json
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

from . import TOPICS  # noqa: E402
from ._common import Config, Row, fmt_value, loadavg, machine  # noqa: E402


def table(rows: list[Row]) -> str:
    """The Markdown table of the rows."""
    lines = [
        "| Topic | Case | N | jaxspline | Baseline | Ratio | Target | Met | Notes |",
        "|---|---|---:|---:|---|---:|---|---|---|",
    ]
    for r in rows:
        ratio = r.ratio
        if ratio is None:
            ratio_s = "—"
        elif r.kind == "speedup" and r.unit == "B":
            ratio_s = f"**{ratio:.3g}x** less"
        elif r.kind == "speedup":
            ratio_s = f"**{ratio:.3g}x** faster" if ratio >= 1 else f"{1 / ratio:.3g}x slower"
        else:
            ratio_s = f"{ratio:.3g}x"
        if r.target is None:
            target = "—"
        else:
            target = f">= {r.target:g}x faster" if r.kind == "speedup" else f"<= {r.target:g}x"
        met = {True: "yes", False: "**no**", None: ""}[r.met]
        base = r.baseline + (f": {fmt_value(r.base, r.unit, r.n)}" if r.base is not None else "")
        lines.append(
            f"| {r.topic} | {r.name} | {r.n:.3g} | {fmt_value(r.ours, r.unit, r.n)} | "
            f"{base or '—'} | {ratio_s} | {target} | {met} | {r.note} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("--smoke", action="store_true", help="tiny sizes (< 1 minute)")
    parser.add_argument("--out", default="benchmark-results", help="directory for the JSON")
    parser.add_argument("--only", default="", help="comma-separated topics (default: all)")
    parser.add_argument("--reps", type=int, default=None, help="repetitions (default 7; 3)")
    args = parser.parse_args(argv)
    topics = [t for t in args.only.split(",") if t] or list(TOPICS)
    unknown = sorted(set(topics) - set(TOPICS))
    if unknown:
        parser.error(f"unknown topics {unknown}; choose from {TOPICS}")
    reps = args.reps if args.reps is not None else (3 if args.smoke else 7)
    cfg = Config(smoke=args.smoke, reps=reps)
    info = machine()
    info["smoke"] = cfg.smoke
    info["reps"] = cfg.reps
    rows: list[Row] = []
    timings = {}
    for topic in topics:
        module = importlib.import_module(f"benchmarks.{topic}")
        t0 = time.perf_counter()
        new = module.run(cfg)
        timings[topic] = {"seconds": time.perf_counter() - t0, "loadavg_after": loadavg()}
        print(
            f"[{topic}: {len(new)} rows, {timings[topic]['seconds']:.1f} s, "
            f"load {timings[topic]['loadavg_after']}]",
            file=sys.stderr,
            flush=True,
        )
        rows += new
    info["loadavg_end"] = loadavg()
    info["topics"] = timings
    text = table(rows)
    print(text)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"machine": info, "rows": [r.as_dict() for r in rows], "table": text}
    (out / "benchmarks.json").write_text(json.dumps(payload, indent=1, default=float))
    print(f"\nwrote {out / 'benchmarks.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
