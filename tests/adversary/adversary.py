#!/usr/bin/python3
"""An adversarial client for regolith-server, written against the wire protocol alone.

It shares no code with the project's C++ client: messages are built at run time from the API's
descriptor set (protoc --descriptor_set_out), calls go through grpcio. It starts a real server
under an address-space cap (prlimit --as), streams a well-behaved rover beside every hostile
stream, and checks that the server stays up, its memory stays bounded, no stream is left open,
the good rover gets every estimate in order, and each attack gets its own specific status.

    /usr/bin/python3 tests/adversary/adversary.py --server BIN --cli BIN --descriptor FILE

Needs python3-grpcio and python3-protobuf (scripts/setup.sh installs them). Prints one line per
case, then "N passed, N failed"; --json FILE writes the results. Exit 1 when a case failed.
"""

import argparse
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import grpc
from google.protobuf import descriptor_pb2, message_factory

SERVICE = "regolith.v1.TerrainAdvisor"
INT64_MAX = 2**63 - 1
INT64_MIN = -(2**63)
TOKENS = {"rover": "adv-rover-token-0123456789", "operator": "adv-operator-token-0123456789",
          "admin": "adv-admin-token-0123456789"}


class Api:
    """Message classes and calls of regolith.v1, from the descriptor set."""

    def __init__(self, descriptor_path, address):
        fds = descriptor_pb2.FileDescriptorSet()
        with open(descriptor_path, "rb") as f:
            fds.ParseFromString(f.read())
        self.types = message_factory.GetMessages(fds.file)
        self.channel = grpc.insecure_channel(
            address, options=[("grpc.max_receive_message_length", 256 << 20),
                              # its own connection, not one shared with other Api objects
                              ("grpc.use_local_subchannel_pool", 1)])
        self.enums = {}
        for fd in fds.file:
            for e in fd.enum_type:
                for v in e.value:
                    self.enums[v.name] = v.number

    def msg(self, type_name, **fields):
        m = self.types["regolith.v1." + type_name]()
        for k, v in fields.items():
            setattr(m, k, v)
        return m

    def unary(self, method, request, token="operator", timeout=30):
        """(status code name, response or details) of one unary call."""
        response_type = {
            "GetMap": "GetMapResponse", "GetMapTile": "GetMapResponse",
            "PlanPath": "PlanPathResponse", "PlanRoutes": "PlanRoutesResponse",
            "GetServerInfo": "ServerInfo", "SaveSnapshot": "SnapshotInfo",
            "LoadModel": "ModelInfo", "GetMetrics": "ServerMetrics",
            "ResetMap": "ResetMapResponse", "ListModels": "ListModelsResponse",
            "ListSnapshots": "ListSnapshotsResponse"}[method]
        call = self.channel.unary_unary(
            "/%s/%s" % (SERVICE, method),
            request_serializer=lambda m: m if isinstance(m, bytes) else m.SerializeToString(),
            response_deserializer=self.types["regolith.v1." + response_type].FromString)
        try:
            return "OK", call(request, timeout=timeout, metadata=auth(token))
        except grpc.RpcError as e:
            return e.code().name, e.details()

    def server_stream(self, method, request, token="operator", timeout=30, take=1):
        response_type = {"ExportMap": "FileChunk", "WatchMap": "MapUpdate",
                         "WatchFleet": "FleetUpdate"}[method]
        call = self.channel.unary_stream(
            "/%s/%s" % (SERVICE, method), request_serializer=lambda m: m.SerializeToString(),
            response_deserializer=self.types["regolith.v1." + response_type].FromString)
        got = []
        try:
            for r in call(request, timeout=timeout, metadata=auth(token)):
                got.append(r)
                if len(got) >= take:
                    return "OK", got
            return "OK", got
        except grpc.RpcError as e:
            return e.code().name, e.details()

    def stream(self, frames, token="rover", timeout=120, pace_s=0.0):
        """Streams raw messages (bytes); (code, details, estimates)."""
        call = self.channel.stream_stream(
            "/%s/StreamTelemetry" % SERVICE, request_serializer=lambda b: b,
            response_deserializer=self.types["regolith.v1.TerrainEstimate"].FromString)

        def gen():
            for f in frames:
                if pace_s:
                    time.sleep(pace_s)
                yield f
        estimates = []
        try:
            for e in call(gen(), timeout=timeout, metadata=auth(token)):
                estimates.append(e)
            return "OK", "", estimates
        except grpc.RpcError as e:
            return e.code().name, e.details(), estimates

    def health(self, service):
        check = self.channel.unary_unary(
            "/grpc.health.v1.Health/Check",
            request_serializer=lambda m: m.SerializeToString(),
            response_deserializer=self.types["grpc.health.v1.HealthCheckResponse"].FromString)
        req = self.types["grpc.health.v1.HealthCheckRequest"](service=service)
        try:
            return "OK", check(req, timeout=5).status
        except grpc.RpcError as e:
            return e.code().name, None


def auth(role):
    return [("authorization", "Bearer " + TOKENS[role])] if role in TOKENS else (
        [("authorization", role)] if role else [])


class Telemetry:
    """Synthetic rover telemetry at the model's rate: IMU, wheels and poses."""

    def __init__(self, api, rate_hz, wheels):
        self.api, self.rate_hz, self.wheels = api, rate_hz, wheels

    def chunk(self, t0_ns, n, rover_id="", dt_ns=None, x0=0.0, speed=0.3, poses=True, seq=0):
        c = self.api.msg("TelemetryChunk", rover_id=rover_id, sequence=seq)
        dt = dt_ns or int(round(1e9 / self.rate_hz))
        for k in range(n):
            t = t0_ns + k * dt
            imu = c.imu.add(time_ns=t)
            imu.angular_velocity_z_rad_s = 0.01 * ((k * 7) % 5 - 2)
            imu.linear_acceleration_z_m_s2 = 9.81 + 0.2 * ((k * 13) % 7 - 3) / 3
            j = c.joints.add(time_ns=t)
            for w in range(self.wheels):
                j.wheels.add(speed_rad_s=1.5 + 0.05 * ((k + w) % 3), effort_nm=2.0)
            if poses:
                x = x0 + speed * (t - t0_ns) * 1e-9
                c.poses.add(time_ns=t, x_m=x, y_m=0.0, z_m=0.0, yaw_rad=0.0)
        return c

    def mission(self, rover_id, seconds, chunk_samples=50, x0=-20.0):
        n = int(seconds * self.rate_hz)
        dt = int(round(1e9 / self.rate_hz))
        t0 = 1_700_000_000_000_000_000
        out = []
        for i, start in enumerate(range(0, n, chunk_samples)):
            c = self.chunk(t0 + start * dt, min(chunk_samples, n - start),
                           rover_id if i == 0 else "", x0=x0 + 0.3 * start / self.rate_hz,
                           seq=i + 1)
            out.append(c.SerializeToString())
        return out


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def rss_kb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


class Server:
    def __init__(self, binary, args, log_path, as_bytes):
        self.log = open(log_path, "w")
        cmd = ["prlimit", "--as=%d" % as_bytes, "--"] if as_bytes else []
        self.proc = subprocess.Popen(cmd + [binary] + args, stdout=self.log,
                                     stderr=subprocess.STDOUT)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.log.close()


def wait_port(path, proc, timeout=60):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc.poll() is not None:
            return None
        if os.path.exists(path):
            with open(path) as f:
                text = f.read().strip()
            if text:
                return int(text)
        time.sleep(0.1)
    return None


class Results:
    def __init__(self):
        self.rows = []

    def check(self, name, ok, detail=""):
        self.rows.append({"case": name, "ok": bool(ok), "detail": str(detail)[:300]})
        print("%s  %s%s" % ("PASS" if ok else "FAIL", name, "" if ok else "  -- " + str(detail)[:300]),
              flush=True)

    def expect(self, name, got, want, detail=""):
        wants = want if isinstance(want, (list, tuple, set)) else [want]
        self.check(name, got in wants, "got %s, want %s %s" % (got, "/".join(wants), detail))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--server", required=True, help="regolith-server binary")
    p.add_argument("--cli", required=True, help="regolith binary (to train the model)")
    p.add_argument("--descriptor", required=True, help="API FileDescriptorSet")
    p.add_argument("--work", default="", help="work folder (default: a temporary one)")
    p.add_argument("--address-space-mb", type=int, default=2048, help="server's prlimit --as")
    p.add_argument("--max-growth-mb", type=float, default=150,
                   help="how much the server's resident memory may grow over the attacks")
    p.add_argument("--json", default="", help="write the results as JSON")
    a = p.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="regolith_adversary_")
    os.makedirs(work, exist_ok=True)
    results = Results()

    # A small model, trained by the real CLI on simulated logs.
    model = os.path.join(work, "models", "cnn")
    if not os.path.exists(os.path.join(model, "bundle.yaml")):
        for cmd in (
            [a.cli, "simulate", "--out", os.path.join(work, "sim"), "--traverses", "2",
             "--waypoints", "3", "--width", "60", "--height", "60"],
            [a.cli, "train", "--data", os.path.join(work, "sim", "logs"), "--out", model,
             "--filters", "8,8", "--kernels", "8,5", "--pool", "4", "--epochs", "1",
             # 10-s split blocks: with 20-s ones this small site's sand can miss training.
             "--block-seconds", "10"]):
            r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            if r.returncode != 0:
                print("setup failed: %s\n%s" % (" ".join(cmd), r.stderr), file=sys.stderr)
                return 1

    tokens = os.path.join(work, "tokens.yaml")
    with open(tokens, "w") as f:
        f.write("tokens:\n")
        for role, token in TOKENS.items():
            f.write("  - {name: adv-%s, sha256: %s, roles: [%s]}\n"
                    % (role, hashlib.sha256(token.encode()).hexdigest(), role))
    data_dir = os.path.join(work, "data")
    port_file = os.path.join(work, "server.port")
    if os.path.exists(port_file):
        os.remove(port_file)
    log_path = os.path.join(work, "server.log")
    server = Server(a.server, [
        "--address", "127.0.0.1:0", "--port-file", port_file, "--model-dir",
        os.path.dirname(model), "--model", "cnn",
        "--data-dir", data_dir, "--tokens", tokens, "--map-origin", "-60,-60",
        "--map-size", "120,120", "--max-message-bytes", str(1 << 20),
        "--max-response-values", "500000", "--max-windows-per-chunk", "16"],
        log_path, a.address_space_mb << 20)
    try:
        port = wait_port(port_file, server.proc)
        results.check("server starts under a %d MiB address-space cap" % a.address_space_mb,
                      port is not None, open(log_path).read()[-2000:])
        if port is None:
            return finish(results, a.json)
        run_attacks(a, results, server, port, work, model, data_dir, tokens, log_path)
    finally:
        server.stop()
    return finish(results, a.json)


def run_attacks(a, results, server, port, work, model, data_dir, tokens, log_path):
    api = Api(a.descriptor, "127.0.0.1:%d" % port)
    code, info = api.unary("GetServerInfo", api.msg("GetServerInfoRequest"), token="rover")
    results.expect("GetServerInfo as a rover", code, "OK", info)
    if code != "OK":
        return
    tel = Telemetry(api, info.model.sample_rate_hz, info.model.wheel_count or 4)
    E = api.enums

    # The reference: the good rover alone.
    good = tel.mission("good-rover", 20)
    code, details, reference = api.stream(good)
    results.check("good rover alone gets estimates", code == "OK" and len(reference) > 0,
                  "%s %s, %d estimates" % (code, details, len(reference)))
    rss_before = rss_kb(server.proc.pid)

    good_result = {}
    # Another client on its own connection, as another rover would be: what an attacker does to
    # its own connection (gRPC drops one that breaks HTTP/2 limits) must not reach it.
    good_api = Api(a.descriptor, "127.0.0.1:%d" % port)

    def good_rover():
        good_result["r"] = good_api.stream(tel.mission("good-rover-2", 20), pace_s=0.02)
    beside = threading.Thread(target=good_rover)
    beside.start()

    dt = int(round(1e9 / tel.rate_hz))
    t0 = 1_700_000_000_000_000_000

    def hostile(name, frames, want, token="rover", timeout=30, via=None):
        started = time.time()
        code, details, _ = (via or api).stream(frames, token=token, timeout=timeout)
        took = time.time() - started
        results.expect("stream: " + name, code, want, "(%s; %.1f s)" % (details, took))
        results.check("stream: %s ends promptly" % name, took < timeout * 0.8, "%.1f s" % took)
        return details

    # Amplification: legal gaps (4.9 s, under the 5-s outage limit) that resample into
    # hundreds of thousands of frames.
    sparse = tel.chunk(t0, 4000, "sparse-large", dt_ns=4_900_000_000, poses=False)
    hostile("4.9-s gaps, %d kB chunk" % (len(sparse.SerializeToString()) // 1024),
            [sparse.SerializeToString()], ["RESOURCE_EXHAUSTED"])
    sparse = tel.chunk(t0, 80, "sparse-5kB", dt_ns=4_900_000_000, poses=False)
    details = hostile("4.9-s gaps, 5 kB chunk", [sparse.SerializeToString()], "RESOURCE_EXHAUSTED")
    results.check("the refusal names its limit", "--max-" in details, details)
    # The same telemetry time split into small chunks is refused by the window cap per chunk
    # only if a chunk completes too many windows; a dense 30-s chunk does.
    dense = tel.chunk(t0, int(30 * tel.rate_hz), "dense")
    hostile("30 s in one chunk (> --max-windows-per-chunk 16)", [dense.SerializeToString()],
            "RESOURCE_EXHAUSTED")
    # Clock arithmetic at the ends of int64.
    hostile("time_ns near INT64_MAX",
            [tel.chunk(INT64_MAX - 10 * dt, 5, "clock-max").SerializeToString()],
            "INVALID_ARGUMENT")
    hostile("time_ns near INT64_MIN",
            [tel.chunk(INT64_MIN + 1, 5, "clock-min").SerializeToString()], "INVALID_ARGUMENT")
    edge = 2**62 - 3 * 10**9
    hostile("time_ns just inside 2^62 (3 s of telemetry)",
            [tel.chunk(edge + k * 50 * dt, 50, "clock-edge" if k == 0 else "",
                       x0=0.3 * k * 50 / tel.rate_hz).SerializeToString() for k in range(6)],
            "OK")
    # Malformed protobuf.
    valid = tel.chunk(t0, 20, "malformed").SerializeToString()
    hostile("garbage bytes", [b"\xff" * 64], "INVALID_ARGUMENT")
    hostile("truncated chunk", [valid[: len(valid) // 2]], "INVALID_ARGUMENT")
    hostile("valid chunk, then garbage", [valid, b"\x0a\xff\xff\xff\xff\x0f"], "INVALID_ARGUMENT")
    # Hostile names and injection.
    hostile("256 KiB rover_id", [tel.chunk(t0, 5, "r" * (256 << 10)).SerializeToString()],
            "RESOURCE_EXHAUSTED")
    hostile("rover_id with a newline (log forging)",
            [tel.chunk(t0, 5, "x\n2026-01-01T00:00:00Z INFO FORGED-EVENT").SerializeToString()],
            "INVALID_ARGUMENT")
    hostile("rover_id with an ANSI escape", [tel.chunk(t0, 5, "\x1b[2Jx").SerializeToString()],
            "INVALID_ARGUMENT")
    # Pose jumps across the map.
    jump = tel.chunk(t0, 20, "teleport")
    jump.poses[10].x_m = 1e6
    hostile("pose jump of 1000 km", [jump.SerializeToString()], "INVALID_ARGUMENT")
    # Oversized message (over --max-message-bytes 1 MiB).
    hostile("oversized chunk", [tel.chunk(t0, 12000, "huge").SerializeToString()],
            "RESOURCE_EXHAUSTED")
    # Auth on the stream.
    hostile("no token", [valid], "UNAUTHENTICATED", token="")
    # gRPC itself refuses metadata over its 8 KiB default, before any handler runs, and may
    # drop that connection before the client has read the status (UNAVAILABLE, broken pipe).
    # It gets a connection of its own: a call right after it on a dropped connection could see
    # the same broken pipe, which says nothing about the server's answer to that call.
    hostile("8 KiB bogus token", [valid], ["UNAUTHENTICATED", "RESOURCE_EXHAUSTED", "UNAVAILABLE"],
            token="Bearer " + "z" * 8192, via=Api(a.descriptor, "127.0.0.1:%d" % port))
    hostile("bogus token", [valid], "UNAUTHENTICATED", token="Bearer not-a-token")
    hostile("operator token streaming", [valid], "PERMISSION_DENIED", token="operator")

    # Requests whose answer would be far larger than the request.
    req = api.msg("GetMapRequest")
    req.layers.extend([E["MAP_LAYER_COST"]] * 100000)
    code, details = api.unary("GetMap", req)
    results.expect("GetMap: one layer 100 000 times", code, "INVALID_ARGUMENT", details)
    req = api.msg("GetMapRequest")
    req.layers.extend([E[n] for n in E if n.startswith("MAP_LAYER_") and n != "MAP_LAYER_UNSPECIFIED"])
    code, details = api.unary("GetMap", req)
    results.expect("GetMap: every layer of the whole map (> --max-response-values)", code,
                   "RESOURCE_EXHAUSTED", details)
    code, details = api.unary("GetMap", api.msg("GetMapRequest"))
    results.expect("GetMap: the default layers of the whole map", code, "OK", details)
    for name, bounds, want in (
            ("1e12 m", (1e12, 1e12, 2e12, 2e12), "OUT_OF_RANGE"),
            ("-1e300 to 1e300 m", (-1e300, -1e300, 1e300, 1e300), "RESOURCE_EXHAUSTED"),
            ("NaN", (float("nan"), 0, 1, 1), "INVALID_ARGUMENT"),
            ("min > max", (10, 10, -10, -10), "INVALID_ARGUMENT")):
        req = api.msg("GetMapRequest")
        req.region.min_x_m, req.region.min_y_m, req.region.max_x_m, req.region.max_y_m = bounds
        req.layers.extend([E[n] for n in E if n.startswith("MAP_LAYER_") and n != "MAP_LAYER_UNSPECIFIED"])
        code, details = api.unary("GetMap", req)
        results.expect("GetMap: region " + name, code, want, details)
    req = api.msg("GetMapTileRequest", tile_row=2**32 - 1, tile_column=2**32 - 1)
    code, details = api.unary("GetMapTile", req)
    results.expect("GetMapTile: row and column 2^32-1", code, "OUT_OF_RANGE", details)
    req = api.msg("WatchMapRequest", tile_size_cells=1024)
    req.layers.extend([E[n] for n in E if n.startswith("MAP_LAYER_") and n != "MAP_LAYER_UNSPECIFIED"])
    code, details = api.server_stream("WatchMap", req, timeout=10)
    results.expect("WatchMap: 1024-cell tiles x every layer", code, "RESOURCE_EXHAUSTED", details)
    # The fleet watch: bounded tracks, operators only, and no rover id reaches it as markup.
    code, details = api.server_stream("WatchFleet", api.msg("WatchFleetRequest", track_points=5000),
                                      timeout=10)
    results.expect("WatchFleet: 5000 track points", code, "INVALID_ARGUMENT", details)
    code, details = api.server_stream("WatchFleet", api.msg("WatchFleetRequest"), token="rover",
                                      timeout=10)
    results.expect("WatchFleet with a rover token", code, "PERMISSION_DENIED", details)
    code, got = api.server_stream("WatchFleet", api.msg("WatchFleetRequest", interval_ms=100),
                                  timeout=10)
    results.check("WatchFleet answers an operator with every rover it remembers",
                  code == "OK" and len(got) == 1 and got[0].initial,
                  "%s %s" % (code, "" if code == "OK" else got))
    if code == "OK":
        ids = [r.rover_id for r in got[0].rovers]
        results.check("WatchFleet carries no refused rover id (newline, escape, 256 KiB)",
                      all(len(i) <= 64 and "\n" not in i and "\x1b" not in i for i in ids),
                      repr(ids[:5]))
    code, details = api.unary("GetMap", b"\xff\xff\xff\xff")
    results.expect("GetMap: garbage request bytes", code, ["INVALID_ARGUMENT", "INTERNAL"], details)

    # Exports of nothing.
    for fmt in ("EXPORT_FORMAT_OCTOMAP", "EXPORT_FORMAT_OCTOMAP_COST", "EXPORT_FORMAT_TERRAIN_OCTREE"):
        req = api.msg("ExportMapRequest", format=E[fmt])
        req.region.min_x_m, req.region.min_y_m, req.region.max_x_m, req.region.max_y_m = (50, 50, 55, 55)
        code, details = api.server_stream("ExportMap", req, take=1000)
        results.expect("ExportMap %s of a region with no observed cells" % fmt, code,
                       "FAILED_PRECONDITION", details)

    # Planning requests.
    def plan(**fields):
        r = api.msg("PlanPathRequest", planner=E["PLANNER_RRT_CONNECT"], time_budget_s=0.2)
        r.start.x_m, r.goal.x_m = -10, 10
        for k, v in fields.items():
            setattr(r, k, v)
        return r
    code, details = api.unary("PlanPath", plan(unknown_cells=99))
    results.expect("PlanPath: unknown_cells = 99", code, "INVALID_ARGUMENT", details)
    code, details = api.unary("PlanPath", plan(time_budget_s=1e9))
    results.expect("PlanPath: a 1e9-s budget", code, "RESOURCE_EXHAUSTED", details)
    code, details = api.unary("PlanPath", plan(risk_weight=float("nan")))
    results.expect("PlanPath: NaN risk weight", code, "INVALID_ARGUMENT", details)
    r = plan()
    r.start.x_m = float("inf")
    code, details = api.unary("PlanPath", r)
    results.expect("PlanPath: infinite start", code, ["INVALID_ARGUMENT", "OUT_OF_RANGE"], details)
    routes = api.msg("PlanRoutesRequest")
    routes.base.CopyFrom(plan())
    routes.risk_weights.extend([0.0] * 100000)
    code, details = api.unary("PlanRoutes", routes)
    results.expect("PlanRoutes: 100 000 risk weights", code, "INVALID_ARGUMENT", details)

    # Names that would leave their folders.
    for name in ("../escape", "a/b", "x\x00y", ".hidden", "n" * 10000, ""):
        code, details = api.unary("SaveSnapshot", api.msg("SaveSnapshotRequest", name=name),
                                  token="admin")
        results.expect("SaveSnapshot %r" % name[:20], code, "INVALID_ARGUMENT", details)
    code, details = api.unary("LoadModel", api.msg("LoadModelRequest", name="../../etc/passwd"),
                              token="admin")
    results.expect("LoadModel ../../etc/passwd", code, "INVALID_ARGUMENT", details)
    # Novelty operating points no threshold can have.
    for share in (float("nan"), float("inf"), -0.5, 0.9, 1e-300):
        code, details = api.unary("LoadModel", api.msg("LoadModelRequest", name="cnn",
                                                       novelty_false_alarm=share), token="admin")
        results.expect("LoadModel novelty_false_alarm %r" % share, code, "INVALID_ARGUMENT",
                       details)
    code, details = api.unary("ResetMap", api.msg("ResetMapRequest"), token="operator")
    results.expect("ResetMap as an operator", code, "PERMISSION_DENIED", details)

    # Afterwards: the good rover, memory, open streams, health.
    beside.join(300)
    code, details, estimates = good_result.get("r", ("NOT_RUN", "", []))
    results.check("good rover beside the attacks gets every estimate",
                  code == "OK" and len(estimates) == len(reference),
                  "%s %s: %d of %d" % (code, details, len(estimates), len(reference)))
    results.check("... in window order",
                  [e.window_index for e in estimates] == list(range(len(estimates))), "")
    results.check("server still running", server.proc.poll() is None, server.proc.poll())
    for service in ("", SERVICE):
        code, status = api.health(service)
        results.check("health %r is SERVING" % service, code == "OK" and status == 1,
                      "%s %s" % (code, status))
    active = None
    for _ in range(100):
        code, m = api.unary("GetMetrics", api.msg("GetMetricsRequest"))
        active = m.active_streams if code == "OK" else None
        if active == 0:
            break
        time.sleep(0.1)
    results.check("no stream left open (active_streams = 0)", active == 0, active)
    growth_mb = (rss_kb(server.proc.pid) - rss_before) / 1024
    results.check("resident memory grew by %.0f MB (< %.0f MB)" % (growth_mb, a.max_growth_mb),
                  growth_mb < a.max_growth_mb, growth_mb)
    with open(log_path) as f:
        log = f.read()
    forged = [line for line in log.splitlines() if line.startswith("2026-01-01T00:00:00Z")]
    results.check("no forged log line", not forged, forged[:1])

    # Operating mistakes: a second server on the same port or data folder, config typos.
    second = subprocess.run([a.server, "--address", "127.0.0.1:%d" % port, "--model", model],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60)
    results.check("a second server on the same port fails", second.returncode != 0,
                  second.stdout[-300:])
    second = subprocess.run(
        [a.server, "--address", "127.0.0.1:%d" % free_port(), "--model", model, "--data-dir",
         data_dir], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60)
    results.check("a second server on the same --data-dir fails naming the holder",
                  second.returncode != 0 and ("pid %d" % server.proc.pid) in second.stdout,
                  second.stdout[-300:])
    code, info2 = api.unary("GetServerInfo", api.msg("GetServerInfoRequest"), token="rover")
    results.expect("the first server still answers", code, "OK", info2)
    config = os.path.join(work, "typo.yaml")
    with open(config, "w") as f:
        f.write("model: %s\nresolutoin: 0.25\n" % model)
    r = subprocess.run([a.server, "--config", config], stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True, timeout=60)
    results.check("server config typo is an error naming the key",
                  r.returncode == 2 and "resolutoin" in r.stdout, "%d %s" % (r.returncode, r.stdout[-300:]))
    with open(config, "w") as f:
        f.write("sever: 127.0.0.1:%d\n" % port)
    r = subprocess.run([a.cli, "info", "--config", config], stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True, timeout=60)
    results.check("client config typo is an error naming the key",
                  r.returncode == 2 and "sever" in r.stdout, "%d %s" % (r.returncode, r.stdout[-300:]))
    r = subprocess.run([a.cli, "info", "--config", os.path.join(work, "missing.yaml")],
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60)
    results.check("a missing client config is an error naming the file",
                  r.returncode == 2 and "missing.yaml" in r.stdout, "%d %s" % (r.returncode, r.stdout[-300:]))


def finish(results, json_path):
    passed = sum(r["ok"] for r in results.rows)
    failed = len(results.rows) - passed
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"passed": passed, "failed": failed, "cases": results.rows}, f, indent=2)
    print("%d passed, %d failed" % (passed, failed))
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
