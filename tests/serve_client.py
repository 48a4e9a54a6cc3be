#!/usr/bin/env python3
"""A short client for `quell serve` (standard library only): what a mission script, or the
ROS 2 / MAVLink bridges README's Operation section sketches, needs of the protocol.

    python3 tests/serve_client.py --map MAP.toml [--quell PATH] [--socket PATH]

starts `quell serve --pace fast --map MAP.toml` (or connects to a service already running on
--socket), homes the arm, moves it to the paper's poses A, B and C, each after a home, runs a
trajectory through three poses, and prints one JSON line per motion with its residual. With
--schemas README.md, every event is also checked against README's JSON schemas (this needs the
`jsonschema` package).
"""

import argparse
import json
import socket
import subprocess
import sys


class Quell:
    """One connection to `quell serve`: requests out, events in, one motion at a time."""

    def __init__(self, command=None, socket_path=None, check=None):
        if socket_path:
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.sock.connect(socket_path)
            self.events = self.sock.makefile("r", encoding="utf-8")
            self.requests = self.sock.makefile("w", encoding="utf-8")
            self.proc = None
        else:
            self.proc = subprocess.Popen(
                command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
            )
            self.events, self.requests = self.proc.stdout, self.proc.stdin
        self.check = check or (lambda event: None)
        self.count = 0
        self.ready = self.next_event()
        assert self.ready["event"] == "ready", self.ready

    def next_event(self):
        line = self.events.readline()
        if not line:
            raise EOFError("quell serve closed the connection")
        event = json.loads(line)
        self.check(event)
        return event

    def send(self, request):
        self.requests.write(json.dumps(request) + "\n")
        self.requests.flush()

    def ask(self, **request):
        """Sends one request and waits for its outcome: `done`, `status`, `stopped`, or an
        `error` (raised). Progress events on the way are printed to stderr."""
        self.count += 1
        rid = f"py-{self.count}"
        self.send({"id": rid, **request})
        while True:
            event = self.next_event()
            if event.get("id") != rid:
                continue
            kind = event["event"]
            if kind == "progress":
                print(f"  {rid}: {event['phase']} at {event['t_s']:.1f} s", file=sys.stderr)
            elif kind == "error":
                raise RuntimeError(f"{event['code']}: {event['message']}")
            elif kind in ("done", "status", "stopped"):
                return event

    def home(self):
        return self.ask(home=True)

    def move(self, to_deg, **options):
        return self.ask(move={"to_deg": list(to_deg), **options})

    def trajectory(self, points, **options):
        return self.ask(trajectory={"points": points, **options})

    def status(self):
        return self.ask(status=True)

    def close(self):
        """Ends the session: the end of stdin stops the service (a socket client just goes)."""
        self.requests.close()
        if self.proc:
            for event in iter(self.events.readline, ""):
                self.check(json.loads(event))
            return self.proc.wait(timeout=60)
        self.sock.close()
        return 0


def schema_checker(readme):
    """Checks each event against README's schema for it (the ```json blocks after a line
    naming `"event": "NAME"`)."""
    import jsonschema

    schemas, text = {}, open(readme, encoding="utf-8").read()
    for block in text.split("```json\n")[1:]:
        body = block.split("```", 1)[0]
        try:
            schema = json.loads(body)
        except ValueError:
            continue
        name = schema.get("properties", {}).get("event", {}).get("const")
        if name:
            schemas[name] = schema
    if not schemas:
        sys.exit(f"no event schemas in {readme}")

    def check(event):
        schema = schemas.get(event.get("event"))
        if schema is None:
            raise AssertionError(f"no schema in {readme} for {event}")
        jsonschema.validate(event, schema)

    return check, schemas


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quell", default="quell", help="the quell binary")
    parser.add_argument("--map", help="the map to serve with")
    parser.add_argument("--socket", help="connect to a running service instead")
    parser.add_argument("--schemas", help="README.md: check every event against its schemas")
    args = parser.parse_args()
    check, names = (None, [])
    if args.schemas:
        check, names = schema_checker(args.schemas)
    command = [args.quell, "serve", "--pace", "fast"] + (["--map", args.map] if args.map else [])
    quell = Quell(command=command, socket_path=args.socket, check=check)
    for name, pose in (("A", (45, 45)), ("B", (15, 15)), ("C", (75, 60))):
        quell.home()
        done = quell.move(pose)
        residual = done["residual"]
        print(json.dumps({"pose": name, "to_deg": done["to_deg"],
                          "imu_tip_p2p_mm": residual["imu_tip_p2p_mm"],
                          "settle_s": residual["settle_s"],
                          "impulses": len(done["shaper"]["impulses"]) if done.get("shaper") else 1,
                          "latency_ms": done["latency_ms"]}))
    quell.home()
    done = quell.trajectory([
        {"t_s": 2.0, "pos_deg": [30, 20]},
        {"t_s": 4.0, "pos_deg": [60, 50]},
        {"t_s": 5.5, "pos_deg": [75, 60]},
    ])
    print(json.dumps({"trajectory": [w["pos_deg"] for w in done["waypoints"]],
                      "closest_deg": [round(w["closest_deg"], 3) for w in done["waypoints"]],
                      "imu_tip_p2p_mm": done["residual"]["imu_tip_p2p_mm"]}))
    status = quell.status()
    print(json.dumps({"goal_deg": status["goal_deg"], "motions": status["motions"]}))
    try:
        quell.move((200, 0))
    except RuntimeError as refused:
        print(json.dumps({"refused": str(refused)}))
    code = quell.close()
    if args.schemas:
        print(json.dumps({"schemas": sorted(names)}))
    sys.exit(code)


if __name__ == "__main__":
    main()
