"""Load on `trustmotion serve` (issue 31 §3): concurrent clients on loopback against sequential `generate` calls.

    python benchmarks/serve.py --store benchmarks/results/speed_serve.json   # 16 clients 60 s, 50 clients 120 s
    python benchmarks/serve.py --clients 4 --duration 10 --sequential 8      # a short smoke run

First the same work done one request at a time in this process (``trustmotion.generate``: the prompt gate, then the
bundled DiP) and the server's largest batch as one forward, then a real server (``trustmotion serve`` on 127.0.0.1,
its defaults) under each number of clients for a bounded time. Each client submits a motion, waits for it on the
job's event stream and fetches the result with its joints, then submits the next; a request's latency runs from its
POST to the joints received. Errors are any response other than the expected ones, and any failed job. Throughput
counts motions whose result arrived within the phase. The sequential run is repeated after the served phases; the
batching gain is the served motions/s over the mean sequential motions/s.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `benchmarks.common` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info, markdown_table  # noqa: E402

SECTION = "Service load (trustmotion serve)"
PROMPTS = ["a person waves with both hands", "a person walks forward", "a man jumps up and down twice",
           "someone turns around slowly", "a person bows politely", "a person sits down and stands up again",
           "someone claps hands above the head", "a person jogs in place"]
TARGET_CLIENTS, TARGET_GAIN = 16, 2.0


def sequential(n: int, seconds: float) -> dict[str, Any]:
    """``n`` requests one after another through the Python API (gate + generation), after one warm-up."""
    import trustmotion

    trustmotion.generate(PROMPTS[0], seconds=seconds, seed=0)
    times = []
    for k in range(n):
        t0 = time.perf_counter()
        trustmotion.generate(PROMPTS[k % len(PROMPTS)], seconds=seconds, seed=k)
        times.append(time.perf_counter() - t0)
    return {"requests": n, "total_s": round(sum(times), 3), "motions_per_s": round(n / sum(times), 3),
            "latency_s": percentiles(times)}


def one_batch(rows: int, seconds: float) -> dict[str, Any]:
    """The batching ceiling: the generator alone (no HTTP, no gate), ``rows`` motions (the server's largest batch)
    in one forward against one motion a forward; each warmed up, then the best of three."""
    from trustmotion.generation.pipeline import load_generator, seconds_to_frames

    gen, frames = load_generator("dip"), seconds_to_frames(seconds)

    def best(n: int) -> float:
        prompts = [PROMPTS[k % len(PROMPTS)] for k in range(n)]
        times = []
        for _ in range(4):  # the first call of a batch shape is a warm-up
            t0 = time.perf_counter()
            gen.generate(prompts, [frames] * n, seed=list(range(n)))
            times.append(time.perf_counter() - t0)
        return min(times[1:])

    single, batched = best(1), best(rows)
    return {"motions": rows, "seconds": round(batched, 3), "motions_per_s": round(rows / batched, 3),
            "single_motions_per_s": round(1 / single, 3)}


def baseline(store: dict[str, Any]) -> float:
    """Sequential motions/s: the mean of the runs before and after the served phases (this machine's speed
    drifts between minutes, so a ratio against one of them alone would carry that drift)."""
    runs = [store["sequential"], *([store["sequential_after"]] if "sequential_after" in store else [])]
    return statistics.fmean(r["motions_per_s"] for r in runs)


def percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    q = statistics.quantiles(values, n=100, method="inclusive") if len(values) > 1 else [values[0]] * 99
    return {"p50": round(q[49], 3), "p95": round(q[94], 3), "p99": round(q[98], 3)}


async def client(http: Any, base: str, seconds: float, deadline: float, k: int, out: dict[str, list]) -> None:
    n = 0
    while time.perf_counter() < deadline:
        t0 = time.perf_counter()
        body = {"prompt": PROMPTS[(k + n) % len(PROMPTS)], "seconds": seconds, "seed": 1000 * k + n}
        r = await http.post(f"{base}/v1/motions", json=body)
        if r.status_code != 202:
            out["errors"].append(f"POST {r.status_code}: {r.text[:120]}")
            await asyncio.sleep(0.5)
            continue
        job = r.json()["id"]
        async with http.stream("GET", f"{base}/v1/motions/{job}/events") as events:
            async for line in events.aiter_lines():
                if line.startswith("event: ") and line[7:] in ("done", "failed"):
                    break
        r = await http.get(f"{base}/v1/motions/{job}")
        result = r.json() if r.status_code == 200 else {}
        if result.get("status") != "done":
            out["errors"].append(f"job {job}: {result.get('error', r.status_code)}")
            continue
        done = time.perf_counter()
        if done <= deadline:
            out["latency"].append(done - t0)
            out["batch"].append(result["timings"]["batch_motions"])
        n += 1


async def phase(base: str, clients: int, duration: float, seconds: float) -> dict[str, Any]:
    import httpx

    out: dict[str, list] = {"latency": [], "errors": [], "batch": []}
    limits = httpx.Limits(max_connections=clients * 2 + 4)
    async with httpx.AsyncClient(timeout=600, limits=limits) as http:
        start = time.perf_counter()
        deadline = start + duration
        await asyncio.gather(*(client(http, base, seconds, deadline, k, out) for k in range(clients)))
    done = len(out["latency"])
    return {"clients": clients, "duration_s": duration, "motions": done, "errors": len(out["errors"]),
            "error_examples": out["errors"][:5], "motions_per_s": round(done / duration, 3),
            "latency_s": percentiles(out["latency"]),
            "mean_batch": round(statistics.fmean(out["batch"]), 2) if out["batch"] else None}


def serve(args: argparse.Namespace) -> list[dict[str, Any]]:
    import socket

    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    base = f"http://127.0.0.1:{port}"
    store = Path(tempfile.mkdtemp(prefix="trustmotion-serve-bench-"))
    log = open(store / "server.log", "ab")  # noqa: SIM115 - open for the server's life
    proc = subprocess.Popen([sys.executable, "-m", "trustmotion.cli", "serve", "--port", str(port), "--store",
                             str(store / "jobs"), "--keep-hours", "1"], stdout=log, stderr=subprocess.STDOUT)
    try:
        end = time.time() + 120
        while True:
            try:
                if httpx.get(f"{base}/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if proc.poll() is not None or time.time() > end:
                raise SystemExit(f"the server did not start: {(store / 'server.log').read_text()[-1500:]}")
            time.sleep(0.3)
        asyncio.run(phase(base, 2, 5.0, args.seconds))  # warm-up
        results = []
        for clients, duration in zip(args.clients, args.duration, strict=True):
            r = asyncio.run(phase(base, clients, duration, args.seconds))
            print(json.dumps(r), flush=True)
            results.append(r)
        return results
    finally:
        proc.terminate()
        proc.wait(30)
        log.close()


def format_section(store: dict[str, Any]) -> str:
    base = baseline(store)

    def seq_row(label: str, seq: dict[str, Any]) -> list[Any]:
        lat = seq["latency_s"]
        return [label, 1, seq["requests"], 0, f"{seq['motions_per_s']:.2f}", f"{seq['motions_per_s'] / base:.2f}",
                lat["p50"], lat["p95"], lat["p99"], "1"]

    rows = [seq_row("sequential `trustmotion.generate`, before", store["sequential"])]
    if "sequential_after" in store:
        rows.append(seq_row("sequential `trustmotion.generate`, after", store["sequential_after"]))
    one = store["one_batch"]
    if "single_motions_per_s" in one:
        rows.append(["one motion a forward in process (no HTTP, no gate)", "-", 1, 0,
                     f"{one['single_motions_per_s']:.2f}", f"{one['single_motions_per_s'] / base:.2f}",
                     "-", "-", "-", 1])
    rows.append([f"one batch of {one['motions']} in process (no HTTP, no gate)", "-", one["motions"], 0,
                 f"{one['motions_per_s']:.2f}", f"{one['motions_per_s'] / base:.2f}", "-", "-", "-", one["motions"]])
    for r in store["served"]:
        lat = r["latency_s"]
        rows.append([f"served, {r['clients']} clients, {r['duration_s']:g} s", r["clients"], r["motions"], r["errors"],
                     f"{r['motions_per_s']:.2f}", f"{r['motions_per_s'] / base:.2f}",
                     lat.get("p50", "-"), lat.get("p95", "-"), lat.get("p99", "-"), r["mean_batch"]])
    m = store["machine"]
    at16 = next((r for r in store["served"] if r["clients"] == TARGET_CLIENTS), None)
    verdict = ""
    if at16 is not None:
        gain = at16["motions_per_s"] / base
        verdict = (f"At {TARGET_CLIENTS} clients the gain is {gain:.2f}× (target ≥ {TARGET_GAIN:g}×: "
                   f"{'met' if gain >= TARGET_GAIN else 'not met'}).")
        if "single_motions_per_s" in one:
            verdict += (f" The generator alone runs {one['motions']} motions in one forward at "
                        f"{one['motions_per_s'] / one['single_motions_per_s']:.2f}× its speed one motion a "
                        "forward (each warmed up, best of three): what batching itself adds on this CPU, where "
                        "the forward is bound by arithmetic.")
        else:
            verdict += (f" One forward of {one['motions']} motions, with nothing else running, is "
                        f"{one['motions_per_s'] / base:.2f}× — the ceiling batching can reach on this CPU, where "
                        "the forward is bound by arithmetic.")
    return "\n".join([
        f"Bundled DiP, {store['seconds']:g}-second motions, fp32, the server's defaults (batch window "
        f"{store['settings']['batch_window_s']} s, at most {store['settings']['max_batch']} motions a batch); "
        "client and server on one machine over loopback. Latency in seconds from POST to the joints received. "
        "× sequential is against the mean of the sequential runs before and after the served ones.",
        "",
        markdown_table(["run", "clients", "motions", "errors", "motions/s", "× sequential", "p50", "p95", "p99",
                        "mean batch"], rows),
        "",
        verdict,
        "",
        f"Machine: {m['cpu']} ({m['logical_cpus']} logical CPUs), torch {m['torch']}, {m['threads']} threads, "
        f"load {m['load_average']}, {m['date_utc']}.",
        f"Reproduce: `{store['command']}`",
    ]).strip()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--clients", type=int, nargs="+", default=[16, 50])
    p.add_argument("--duration", type=float, nargs="+", default=None,
                   help="seconds per client count (default 60 for 16 clients, 120 for 50, else 60)")
    p.add_argument("--seconds", type=float, default=4.0, help="motion length (default 4)")
    p.add_argument("--sequential", type=int, default=32, help="requests of the sequential baseline (default 32)")
    p.add_argument("--store", type=Path, help="write the results JSON here (benchmarks/results_md.py renders it)")
    args = p.parse_args(argv)
    if args.duration is None:
        args.duration = [120.0 if c == 50 else 60.0 for c in args.clients]
    if len(args.duration) != len(args.clients) or min(args.clients) < 1:
        p.error("give one --duration per --clients value, and positive client counts")
    import trustmotion  # noqa: F401 - before torch: it chooses OpenMP's wait policy, as the server does
    from trustmotion.serve.service import ServeSettings

    defaults = ServeSettings(store=Path("."))  # what `trustmotion serve` runs with
    seq = sequential(args.sequential, args.seconds)
    one = one_batch(min(args.sequential, defaults.max_batch_rows), args.seconds)
    print(json.dumps({"sequential": seq, "one_batch": one}), flush=True)
    store = {"machine": machine_info(), "command": command_line("serve.py", argv), "seconds": args.seconds,
             "settings": {"batch_window_s": defaults.batch_window_s, "max_batch": defaults.max_batch_rows},
             "sequential": seq, "one_batch": one, "served": serve(args)}
    store["sequential_after"] = sequential(args.sequential, args.seconds)
    print(json.dumps({"sequential_after": store["sequential_after"]}), flush=True)
    text = format_section(store)
    print(text)
    if args.store is not None:
        args.store.parent.mkdir(parents=True, exist_ok=True)
        args.store.write_text(json.dumps(store, indent=1) + "\n")
        print(f"wrote {args.store}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
