#!/usr/bin/env python3
"""Runs a policy exported by `nge export --policy-out DIR` in MuJoCo, without nge.

    python3 python/nge_policy.py OUT.xml DIR [--episodes N] [--seed S] [--json]
                                 [--reset-noise X] [--stochastic] [--trace N]

Reads DIR/manifest.json (schema nge-policy-2, see the README) and DIR/policy_mlp.safetensors,
builds each node's observation from MuJoCo's data exactly as nge does, runs the network with
numpy, steps the robot with the task's frame skip, and computes the task's reward and fall rule.
Prints each episode's return and length, or with --json an object with `returns`, `lengths`,
`exploded` and `invalid` like `nge rollout --json`.

Depends on numpy and mujoco only (the `safetensors` package is used when present). The
networks that are a plain MLP on a fixed robot are supported: `hyper` (nge's default) and `mlp`.
Reset noise is drawn with numpy's generator, so episodes start from other noise than nge's;
with --reset-noise 0 both start from the model's initial configuration and agree step by step.
"""
import argparse
import json
import math
import os
import struct
import sys

import mujoco
import numpy as np

KINDS = ["root", "body", "joint", "tendon"]
FEATURES = {"root": 11, "body": 10, "joint": 4, "tendon": 2}


def read_safetensors(path):
    """The tensors of a safetensors file as numpy arrays."""
    try:
        from safetensors.numpy import load_file

        return load_file(path)
    except ImportError:
        pass
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    dtypes = {"F32": np.float32, "F64": np.float64, "I64": np.int64, "I32": np.int32}
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        start, end = info["data_offsets"]
        raw = data[8 + n + start : 8 + n + end]
        out[name] = np.frombuffer(raw, dtype=dtypes[info["dtype"]]).reshape(info["shape"])
    return out


class Policy:
    """The exported network and the way nge reads a robot's state into its input."""

    def __init__(self, folder):
        with open(os.path.join(folder, "manifest.json")) as f:
            self.m = json.load(f)
        if self.m.get("format") != "nge-policy-2":
            sys.exit(f"{folder}: manifest format {self.m.get('format')!r}, expected nge-policy-2")
        mlp = self.m.get("mlp")
        if mlp is None:
            kind = self.m["network"].get("kind")
            sys.exit(f"{folder}: the {kind} network is not exported as an MLP; this runner runs hyper and mlp")
        t = read_safetensors(os.path.join(folder, mlp["file"]))
        self.layers = [(t[f"policy.{i}.weight"], t[f"policy.{i}.bias"]) for i in range(mlp["layers"])]
        self.log_std = t["log_std"]
        self.ones = mlp["input"].endswith("then 1.0")
        self.nodes = {k: [n for n in self.m["node_order"] if n["kind"] == k] for k in KINDS}
        self.norms = dict(zip(KINDS, self.m["observation"]["normalizer"]))
        self.geom_node = self.m["observation"]["geom_body_node"]
        self.root = self.m["observation"]["root_body"]
        body_nodes = [n["index"] for n in self.nodes["body"]]
        self.body_slot = {idx: i for i, idx in enumerate(body_nodes)}

    def observe(self, model, data):
        """Per kind, the [nodes, features] observation as nge computes it (float32)."""
        root = self.root
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, root, vel, 0)
        obs = {"root": [[data.xpos[root][2], *data.xquat[root], *vel[3:], *vel[:3]]]}
        touching = [0.0] * len(self.nodes["body"])
        for c in data.contact[: data.ncon]:
            for g in c.geom:
                node = self.geom_node[max(int(g), 0)] if max(int(g), 0) < len(self.geom_node) else None
                if node is not None:
                    touching[self.body_slot[node]] = 1.0
        rows = []
        for i, n in enumerate(self.nodes["body"]):
            b = n["mujoco_id"]
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
            rows.append([*(data.xpos[b] - data.xpos[root]), *vel[3:], *vel[:3], touching[i]])
        obs["body"] = rows
        rows = []
        for n in self.nodes["joint"]:
            qa, da = n["qpos_address"], n["dof_address"]
            if n["joint_type"] == "ball":
                rows.append(list(data.qpos[qa : qa + 4]))
                continue
            q = data.qpos[qa]
            a, b = (math.sin(q), math.cos(q)) if n["joint_type"] == "hinge" else (q, 1.0)
            half = n["range_half_width"]
            rows.append([a, b, data.qvel[da], (q - n["range_center"]) / half if half > 0 else 0.0])
        obs["joint"] = rows
        obs["tendon"] = [[data.ten_length[n["mujoco_id"]], data.ten_velocity[n["mujoco_id"]]] for n in self.nodes["tendon"]]
        return {k: np.array(v, dtype=np.float64).reshape(-1, FEATURES[k]).astype(np.float32) for k, v in obs.items()}

    def normalize(self, kind, x):
        n = self.norms[kind]
        mean, var = np.array(n["mean"]), np.maximum(np.array(n["var"]), n["var_floor"])
        z = (x.astype(np.float64) - mean) / np.sqrt(var)
        return np.clip(z, -n["clip"], n["clip"]).astype(np.float32)

    def mean_action(self, obs):
        parts = []
        for k in KINDS:
            x = self.normalize(k, obs[k])
            if self.ones:
                x = np.concatenate([x, np.ones((x.shape[0], 1), np.float32)], axis=1)
            parts.append(x.reshape(-1))
        h = np.concatenate(parts).astype(np.float32)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i + 1 < len(self.layers):
                h = np.tanh(h)
        return h


class Episode:
    """The task of the manifest on one MjData: reset, step, reward, fall rule, instability."""

    def __init__(self, model, manifest):
        self.model, self.data = model, mujoco.MjData(model)
        self.task, self.derived = manifest["task"], manifest["task_derived"]
        self.root = manifest["observation"]["root_body"]
        # Action k drives MuJoCo actuator ctrl_index[k]; actuators on other top-level bodies stay 0.
        self.ctrl_index = [a["index"] for a in manifest["actuators"]]
        self.axis = {"x": 0, "y": 1}[self.task["axis"]]
        progress = self.task["progress"]
        self.subtree = isinstance(progress, dict) and "subtree-velocity" in progress
        self.clip = progress["subtree-velocity"]["clip"] if self.subtree else None

    def reset(self, rng, noise):
        mujoco.mj_resetData(self.model, self.data)
        if noise > 0:
            self.data.qpos[:] += rng.uniform(-noise, noise, self.model.nq)
            self.data.qvel[:] += rng.uniform(-noise, noise, self.model.nv)
            mujoco.mj_normalizeQuat(self.model, self.data.qpos)
        mujoco.mj_forward(self.model, self.data)

    def position(self):
        src = self.data.subtree_com if self.subtree else self.data.xpos
        return src[self.root][self.axis]

    def unstable(self):
        w = self.data.warning
        bad = [mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC]
        if any(w[int(k)].number > 0 for k in bad):
            return True
        state = np.concatenate([self.data.qpos, self.data.qvel])
        return not np.all(np.isfinite(state)) or np.max(np.abs(self.data.qvel), initial=0.0) > 1e3

    def fallen(self):
        z = self.derived.get("fallen_below_z")
        if z is not None and self.data.xpos[self.root][2] < z:
            return True
        touch = self.derived.get("root_contact")
        if touch is not None:
            root, floor = set(touch["root_geoms"]), set(touch["floor_geoms"])
            for c in self.data.contact[: self.data.ncon]:
                a, b = int(c.geom[0]), int(c.geom[1])
                if (a in root and b in floor) or (b in root and a in floor):
                    return True
        up = self.derived.get("upright")
        if up is not None:
            r = self.data.xmat[self.root].reshape(3, 3)
            return (r @ np.array(up["up_in_root_frame"]))[2] < up["cos_limit"]
        return False

    def step(self, action):
        m, d = self.model, self.data
        cost = 0.0
        for k, a in zip(self.ctrl_index, np.asarray(action, dtype=np.float64)):
            a = a if math.isfinite(a) else 0.0
            if m.actuator_ctrllimited[k]:
                lo, hi = m.actuator_ctrlrange[k]
                a = min(max(a, lo), hi)
            d.ctrl[k] = a
            cost += a * a
        before = self.position()
        for _ in range(self.task["frame_skip"]):
            mujoco.mj_step(m, d)
        unstable = self.unstable()
        v = (self.position() - before) / self.derived["action_dt"]
        if self.clip is not None:
            v = min(max(v, -self.clip), self.clip)
        alive = 0.0 if self.fallen() else self.task.get("alive_bonus", 0.0)
        reward = 0.0 if unstable or not math.isfinite(v) else v - self.task["ctrl_cost"] * cost + alive
        return reward, unstable, unstable or self.fallen()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("xml", help="the MJCF written by nge export")
    ap.add_argument("policy", help="the folder written by nge export --policy-out")
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reset-noise", type=float, default=None, help="default: the task's")
    ap.add_argument("--stochastic", action="store_true", help="sample actions from the Gaussian")
    ap.add_argument("--trace", type=int, default=0, help="also print the first N mean actions of episode 0")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    policy = Policy(a.policy)
    model = mujoco.MjModel.from_xml_path(a.xml)
    ep = Episode(model, policy.m)
    rng = np.random.default_rng(a.seed)
    noise = policy.m["task"]["reset_noise"] if a.reset_noise is None else a.reset_noise
    out = {"returns": [], "lengths": [], "exploded": 0, "invalid": None}
    trace = []
    for e in range(a.episodes):
        ep.reset(rng, noise)
        ret, steps, exploded = 0.0, 0, False
        while steps < policy.m["task"]["episode_steps"]:
            mean = policy.mean_action(policy.observe(model, ep.data))
            if e == 0 and len(trace) < a.trace:
                trace.append([float(x) for x in mean])
            act = mean + rng.standard_normal(mean.shape).astype(np.float32) * np.exp(policy.log_std) if a.stochastic else mean
            r, exploded, done = ep.step(act)
            ret += r
            steps += 1
            if done:
                break
        out["returns"].append(ret)
        out["lengths"].append(steps)
        out["exploded"] += int(exploded)
    if out["exploded"]:
        out["invalid"] = f"unstable physics in {out['exploded']} of {a.episodes} episodes"
    if a.trace:
        out["trace"] = trace
    if a.json:
        print(json.dumps(out))
    else:
        for i, (r, n) in enumerate(zip(out["returns"], out["lengths"])):
            print(f"episode {i}: return {r:.3f} over {n} steps")
    return 3 if out["invalid"] else 0


if __name__ == "__main__":
    sys.exit(main())
