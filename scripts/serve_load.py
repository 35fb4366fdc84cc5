#!/usr/bin/env python3
"""A bounded load test of a running `s2a serve` on loopback (scripts/serve_load.sh starts it).

CLIENTS threads send REQUESTS requests in all, a fixed mix drawn with a seeded RNG: valid
storyboards, malformed JSON, oversized bodies, cross-origin posts, edits of the warm-up job and
status polls (request i polls the i-th accepted job, modulo their number). Every answer's status is counted. It checks that no answer is a 5xx, that no job
ever reports a queue place past MAX_QUEUED, that every accepted job finishes done, and that the
server's resident memory once the queue has drained is within 10 % (or 20 MiB) of what it was
after the warm-up. Prints one JSON object; exits 1 when a check fails.

usage: serve_load.py ADDR PID STORYBOARD MAX_QUEUED [CLIENTS REQUESTS DEADLINE_S SEED]
"""
import http.client
import json
import random
import sys
import threading
import time
from collections import Counter


def request(addr, method, path, body=b"", headers=None):
    host, port = addr.rsplit(":", 1)
    c = http.client.HTTPConnection(host, int(port), timeout=60)
    h = {"Content-Type": "application/json"}
    h.update(headers or {})
    try:
        try:
            c.request(method, path, body=body, headers=h)
        except (BrokenPipeError, ConnectionResetError):
            pass  # a server may answer (413) before reading a large body
        r = c.getresponse()
        return r.status, r.read()
    finally:
        c.close()


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def wait_done(addr, job, deadline, watch=lambda: None):
    while time.time() < deadline:
        watch()
        code, body = request(addr, "GET", f"/api/jobs/{job}")
        state = json.loads(body)["state"] if code == 200 else f"http {code}"
        if state not in ("queued", "running"):
            return state
        time.sleep(0.1)
    return "timed out"


def main():
    addr, pid, storyboard, max_queued = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
    clients, total, limit, seed = [int(a) for a in (sys.argv[5:9] + ["8", "200", "600", "1"][len(sys.argv) - 5:])]
    board = open(storyboard, "rb").read()
    start = time.time()
    deadline = start + limit
    # warm-up: one job through, so the baseline memory holds the loaded generator and one result
    code, body = request(addr, "POST", "/api/animate", board)
    assert code == 200, (code, body)
    first = json.loads(body)["job"]
    assert wait_done(addr, first, deadline) == "done"
    baseline = rss_kib(pid)
    rng = random.Random(seed)
    kinds = (["valid"] * 20 + ["malformed"] * 15 + ["oversized"] * 5 + ["cross_origin"] * 10
             + ["edit"] * 10 + ["status"] * 40)
    plan = [rng.choice(kinds) for _ in range(total)]
    lock = threading.Lock()
    statuses, by_kind, accepted, places, errors = Counter(), Counter(), [], [], []
    peak = [baseline]

    def one(i, kind):
        if kind == "valid":
            code, body = request(addr, "POST", "/api/animate", board)
            if code == 200:
                with lock:
                    accepted.append(json.loads(body)["job"])
        elif kind == "malformed":
            code, _ = request(addr, "POST", "/api/animate", board[: len(board) // 2])
        elif kind == "oversized":
            code, _ = request(addr, "POST", "/api/animate", b" " * (2 << 20))
        elif kind == "cross_origin":
            code, _ = request(addr, "POST", "/api/animate", board, {"Origin": "https://evil.example"})
        elif kind == "edit":
            job = first
            edit = json.dumps({"clip": 0, "moves": ["pelvis:5:0.1,0,0"]}).encode()
            code, body = request(addr, "POST", f"/api/jobs/{job}/edit", edit)
            if code == 200:
                with lock:
                    accepted.append(json.loads(body)["job"])
        else:
            with lock:
                jobs = accepted or [first]
                job = jobs[i % len(jobs)]
            code, body = request(addr, "GET", f"/api/jobs/{job}")
            if code == 200:
                s = json.loads(body)
                if s["state"] == "queued":
                    with lock:
                        places.append(s["place"])
        with lock:
            statuses[code] += 1
            by_kind[f"{kind} {code}"] += 1
            peak[0] = max(peak[0], rss_kib(pid))

    def client(k):
        for i in range(k, total, clients):
            if time.time() > deadline:
                return
            try:
                one(i, plan[i])
            except Exception as e:  # a dropped connection is a failure too
                with lock:
                    errors.append(f"{plan[i]}: {e!r}")

    threads = [threading.Thread(target=client, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    def sample():
        peak[0] = max(peak[0], rss_kib(pid))

    ends = Counter(wait_done(addr, job, deadline, sample) for job in accepted)
    time.sleep(0.5)
    drained = rss_kib(pid)
    peak[0] = max(peak[0], drained)
    report = {
        "requests": sum(statuses.values()),
        "statuses": dict(sorted(statuses.items())),
        "by_kind": dict(sorted(by_kind.items())),
        "accepted_jobs": len(accepted),
        "job_ends": dict(ends),
        "max_queue_place_seen": max(places, default=0),
        "rss_mib": {"after_warm_up": round(baseline / 1024, 1), "peak": round(peak[0] / 1024, 1),
                    "drained": round(drained / 1024, 1)},
        "seconds": round(time.time() - start, 1),
        "connection_errors": errors,
    }
    checks = {
        "no 5xx": all(code < 500 for code in statuses),
        "every request answered": not errors and report["requests"] == total,
        "queue bound respected": report["max_queue_place_seen"] <= max_queued,
        "every accepted job done": set(ends) <= {"done"},
        "memory flat once drained": drained <= baseline * 1.1 or drained - baseline <= 20 * 1024,
    }
    report["checks"] = checks
    print(json.dumps(report, indent=1))
    sys.exit(0 if all(checks.values()) else 1)


if __name__ == "__main__":
    main()
