"""`quell serve` in real time: request-to-first-goal latency and the idle load, from the
service's own reports (each `done`'s `latency_ms`; `status`'s `cpu_s` over `uptime_s`).

    python3 benches/serve.py [--quell target/release/quell] [--moves 30] [--idle-s 30]
                             [--profile NAME|PATH] [--map MAP.toml]

Without --map it surveys one on the simulator first (a tenth of a second).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

POSES = [[45, 45], [0, 0], [30, 60], [60, 30], [90, 90], [10, 80]]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quell", default="target/release/quell")
    ap.add_argument("--moves", type=int, default=30)
    ap.add_argument("--idle-s", type=float, default=30.0)
    ap.add_argument("--profile")
    ap.add_argument("--map")
    a = ap.parse_args()
    scratch = tempfile.mkdtemp()
    the_map = a.map or os.path.join(scratch, "map.toml")
    if not a.map:
        subprocess.run([a.quell, "--quiet", "survey", "--out", the_map], check=True,
                       stdout=subprocess.DEVNULL)
    profile = ["--profile", a.profile] if a.profile else []
    q = subprocess.Popen([a.quell, "--quiet", *profile, "serve", "--map", the_map],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)

    def send(request):
        q.stdin.write(json.dumps(request) + "\n")
        q.stdin.flush()

    def until(wanted):
        while True:
            line = q.stdout.readline()
            if not line:
                sys.exit("quell serve ended early")
            event = json.loads(line)
            if wanted(event):
                return event

    until(lambda e: e["event"] == "ready")
    latencies = []
    for i in range(a.moves):
        # Shaped moves without the residual window: the next request follows its done at once.
        send({"id": i, "move": {"to_deg": POSES[i % len(POSES)], "measure": False}})
        done = until(lambda e: e.get("id") == i and e["event"] in ("done", "error"))
        if done["event"] != "done" or len(done["shaper"]["impulses"]) < 2:
            sys.exit(f"not a shaped move: {done}")
        latencies.append(done["latency_ms"])
    time.sleep(1.0)
    send({"status": True})
    before = until(lambda e: e["event"] == "status")
    time.sleep(a.idle_s)
    send({"status": True})
    after = until(lambda e: e["event"] == "status")
    q.stdin.close()
    until(lambda e: e["event"] == "shutdown")
    q.wait()
    wall = after["uptime_s"] - before["uptime_s"]
    report = {
        "moves": a.moves,
        "latency_ms_median": statistics.median(latencies),
        "latency_ms_min": min(latencies),
        "latency_ms_max": max(latencies),
        "idle_s": wall,
        "idle_rig_s": after["t_s"] - before["t_s"],
        "idle_cpu_percent": 100.0 * (after["cpu_s"] - before["cpu_s"]) / wall,
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
