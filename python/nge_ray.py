#!/usr/bin/env python3
"""The Ray driver of `nge evolve --executor ray`: started by nge, it reads one JSON line per job
on stdin, runs each as a Ray task that executes `nge job run` on a worker, and answers one JSON
line per job on stdout. A job's input files (its species.xml and the policy it starts from) travel
through Ray with the task and its outputs (the trained policy, stats, train log and result) come
back the same way, so the workers need no shared file system, only the nge binary. Ray retries a
task whose worker dies (max_retries).

    python3 python/nge_ray.py --nge /path/to/nge [--address ADDR] [--retries N]

Protocol (one JSON object per line):
    in:  {"key": K, "job": "/abs/species/job.json"}     run that job
         {"op": "quit"}                                  finish and exit
    out: {"ready": true, "workers": N}                   connected
         {"key": K, "status": "queued"}                 submitted
         {"key": K, "status": "done"}                   outputs written into the job's folder
         {"key": K, "status": "failed", "error": MSG}    no result after the retries
"""
import argparse
import base64
import json
import os
import subprocess
import sys
import tempfile
import threading

OUTPUTS = ("policy.safetensors", "optimizer.safetensors", "stats.json", "train.jsonl", "result.json")


def say(obj, lock=threading.Lock()):
    with lock:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


def read_folder(path, names=None):
    """The files of a folder (all, or `names`) as {name: base64}."""
    out = {}
    if not path or not os.path.isdir(path):
        return out
    for name in names or os.listdir(path):
        p = os.path.join(path, name)
        if os.path.isfile(p):
            with open(p, "rb") as f:
                out[name] = base64.b64encode(f.read()).decode()
    return out


def write_folder(path, files):
    os.makedirs(path, exist_ok=True)
    # result.json last, atomically: its presence means the job is done.
    for name in sorted(files, key=lambda n: n == "result.json"):
        tmp = os.path.join(path, f".{name}.tmp-{os.getpid()}")
        with open(tmp, "wb") as f:
            f.write(base64.b64decode(files[name]))
        os.replace(tmp, os.path.join(path, name))


def run_on_worker(nge, job, species, policy):
    """On a Ray worker: rebuild the job's folder in a temp dir, run `nge job run`, return outputs."""
    with tempfile.TemporaryDirectory(prefix="nge-ray-") as tmp:
        sdir = os.path.join(tmp, "species")
        write_folder(sdir, species)
        job = dict(job, dir=sdir)
        if job.get("init_policy"):
            pdir = os.path.join(tmp, "init_policy")
            write_folder(pdir, policy)
            job["init_policy"] = pdir
        path = os.path.join(sdir, "job.json")
        with open(path, "w") as f:
            json.dump(job, f)
        p = subprocess.run([nge, "job", "run", path], capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"nge job run failed ({p.returncode}): {p.stderr.strip()[-500:]}")
        return read_folder(sdir, OUTPUTS)


def main():
    ap = argparse.ArgumentParser(description="nge's Ray driver (JSON lines on stdin/stdout)")
    ap.add_argument("--nge", required=True, help="the nge binary on the workers")
    ap.add_argument("--address", default=None, help="a Ray cluster (default: start a local one)")
    ap.add_argument("--retries", type=int, default=3)
    a = ap.parse_args()
    try:
        import ray
    except ImportError:
        say({"ready": False, "error": "the ray package is missing: run scripts/setup.sh"})
        return 1
    ray.init(address=a.address, log_to_driver=False, include_dashboard=False, logging_level="WARNING")
    task = ray.remote(num_cpus=1, max_retries=a.retries, retry_exceptions=False)(run_on_worker)
    say({"ready": True, "workers": int(ray.cluster_resources().get("CPU", 0))})
    pending = {}
    lock = threading.Lock()

    def wait_loop():
        while True:
            with lock:
                refs = list(pending)
            if not refs:
                if stop.is_set():
                    return
                stop.wait(0.05)
                continue
            ready, _ = ray.wait(refs, num_returns=1, timeout=0.5)
            for ref in ready:
                with lock:
                    key, folder = pending.pop(ref)
                try:
                    write_folder(folder, ray.get(ref))
                    say({"key": key, "status": "done"})
                except Exception as e:  # the task failed after its retries
                    say({"key": key, "status": "failed", "error": str(e).strip().splitlines()[-1][:500]})

    stop = threading.Event()
    waiter = threading.Thread(target=wait_loop, daemon=True)
    waiter.start()
    for line in sys.stdin:
        msg = json.loads(line)
        if msg.get("op") == "quit":
            break
        with open(msg["job"]) as f:
            job = json.load(f)
        species = read_folder(job["dir"], ["species.xml"])
        policy = read_folder(job.get("init_policy"), ["policy.safetensors", "optimizer.safetensors", "stats.json"])
        ref = task.remote(a.nge, job, species, policy)
        with lock:
            pending[ref] = (msg["key"], job["dir"])
        say({"key": msg["key"], "status": "queued"})
    stop.set()
    waiter.join()
    return 0


if __name__ == "__main__":
    sys.exit(main())
