#!/usr/bin/env python3
"""What a body can do under a planner instead of a learned policy: model-predictive path integral
control (MPPI) on MuJoCo itself, from the body's initial pose, on the walker task's reward. Every
control step samples SAMPLES open-loop action sequences of HORIZON control steps around the plan,
rolls them out on copies of the true state (mujoco.rollout, threaded), weights them by their
returns and takes the weighted mean as the new plan; the first action is applied for real.

It measures a body's physical capability without PPO's learning curve, to ask whether a ranking
that does not wait for a policy would tell the bodies apart. The planner's cost in simulated
environment steps is printed beside its return: SAMPLES x HORIZON per control step taken.

Reward and falls as the walker task (src/sim/env.rs, health.rs; the walker with alive_bonus 1):
the subtree centre of mass's velocity along x (clipped at 10) - 0.001 |a|^2 + 1 while healthy;
the episode ends when the root falls below half its initial height above the floor, tilts past
60 degrees from its initial up direction, or one of its geoms touches the floor.

Usage: planner.py XML [--samples 256] [--horizon 30] [--steps 250] [--sigma 0.5] [--seed 0]
  XML: a standalone robot in a world with a floor (assets/walker.xml, or `nge export`'s output).
  Run with the venv's Python (mujoco is installed there): ${NGE_HOME:-/opt/nge}/venv/bin/python.
Prints one JSON line: xml, return, steps survived, distance, planner env steps, seconds."""
import argparse, json, sys, time

import numpy as np
import mujoco
from mujoco import rollout

FRAME_SKIP, CLIP, CTRL_COST, ALIVE = 10, 10.0, 0.001, 1.0
FALL_FRACTION, MAX_TILT_DEG = 0.5, 60.0
# Sensors added to the root body: subtree COM (3), frame position (3), frame axes (3 x 3).
SENSORS = [
    ("nge_com", mujoco.mjtSensor.mjSENS_SUBTREECOM, mujoco.mjtObj.mjOBJ_BODY),
    ("nge_pos", mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_XBODY),
    ("nge_xaxis", mujoco.mjtSensor.mjSENS_FRAMEXAXIS, mujoco.mjtObj.mjOBJ_XBODY),
    ("nge_yaxis", mujoco.mjtSensor.mjSENS_FRAMEYAXIS, mujoco.mjtObj.mjOBJ_XBODY),
    ("nge_zaxis", mujoco.mjtSensor.mjSENS_FRAMEZAXIS, mujoco.mjtObj.mjOBJ_XBODY),
]


class Body:
    """A compiled robot with the task's fall rule, its control range and the sensors' layout."""

    def __init__(self, xml):
        spec = mujoco.MjSpec.from_file(xml)
        bodies = list(spec.worldbody.bodies)
        if not bodies:
            sys.exit("planner.py: %s has no body under the worldbody" % xml)
        self.root_name = bodies[0].name
        for name, kind, obj in SENSORS:
            spec.add_sensor(name=name, type=kind, objtype=obj, objname=self.root_name)
        self.model = spec.compile()
        m = self.model
        self.data = mujoco.MjData(m)
        mujoco.mj_forward(m, self.data)
        self.root = m.body(self.root_name).id
        self.sensor_at = m.sensor_adr[m.sensor("nge_com").id]
        planes = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
        if not planes:
            sys.exit("planner.py: %s has no floor plane" % xml)
        floor = max(self.data.geom_xpos[g][2] for g in planes)
        z0 = self.data.xpos[self.root][2]
        self.min_z = floor + FALL_FRACTION * (z0 - floor)
        self.up = self.data.xmat[self.root].reshape(3, 3).T @ np.array([0.0, 0.0, 1.0])
        self.cos_limit = np.cos(np.radians(MAX_TILT_DEG))
        self.root_geoms = {g for g in range(m.ngeom) if m.geom_bodyid[g] == self.root}
        self.floor_geoms = set(planes)
        self.lo, self.hi = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
        free = ~m.actuator_ctrllimited.astype(bool)
        self.lo[free], self.hi[free] = -1.0, 1.0
        self.dt = m.opt.timestep * FRAME_SKIP

    def fallen_sensed(self, sd):
        """Fall by height or tilt from sensor rows [..., nsensordata] (contacts are not sensed)."""
        s = sd[..., self.sensor_at:self.sensor_at + 15]
        rot = np.stack([s[..., 6:9], s[..., 9:12], s[..., 12:15]], axis=-1)  # columns: the axes
        return (s[..., 5] < self.min_z) | ((rot @ self.up)[..., 2] < self.cos_limit)

    def fallen_now(self):
        """The task's whole rule on the real state: height, tilt, and the root touching the floor."""
        d = self.data
        if d.xpos[self.root][2] < self.min_z:
            return True
        if (d.xmat[self.root].reshape(3, 3) @ self.up)[2] < self.cos_limit:
            return True
        for c in d.contact[: d.ncon]:
            pair = {c.geom1, c.geom2}
            if pair & self.root_geoms and pair & self.floor_geoms:
                return True
        return False


def plan_returns(body, threads, state, com0, plans):
    """The planning return of each open-loop plan ([K, H, nu]) from `state`."""
    k = plans.shape[0]
    ctrl = np.repeat(plans, FRAME_SKIP, axis=1)
    _, sd = rollout.rollout(body.model, threads, np.tile(state, (k, 1)), ctrl, persistent_pool=True)
    sd = sd[:, FRAME_SKIP - 1 :: FRAME_SKIP, :]  # after each control step
    com = sd[..., body.sensor_at]
    prev = np.concatenate([np.full((k, 1), com0), com[:, :-1]], axis=1)
    v = np.clip((com - prev) / body.dt, -CLIP, CLIP)
    healthy = np.cumprod(~body.fallen_sensed(sd), axis=1).astype(float)
    running = np.concatenate([np.ones((k, 1)), healthy[:, :-1]], axis=1)  # steps before the fall
    return (running * (v - CTRL_COST * (plans**2).sum(-1) + ALIVE * healthy)).sum(1)


def episode(body, args):
    """One planned episode; its return, steps survived and distance travelled."""
    m, d = body.model, body.data
    rng = np.random.default_rng(args.seed)
    threads = [mujoco.MjData(m) for _ in range(args.threads)]
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, kind))
    plan = np.zeros((args.horizon, m.nu))
    total, steps = 0.0, 0
    start = d.subtree_com[body.root][0]
    for _ in range(args.steps):
        mujoco.mj_getState(m, d, state, kind)
        com0 = d.subtree_com[body.root][0]
        noise = rng.normal(0.0, args.sigma, (args.samples, args.horizon, m.nu))
        noise[0] = 0.0  # the current plan is always a candidate
        plans = np.clip(plan[None] + noise, body.lo, body.hi)
        r = plan_returns(body, threads, state, com0, plans)
        w = np.exp((r - r.max()) / (args.temperature * max(1e-6, r.std()) + 1e-9))
        w /= w.sum()
        plan = (w[:, None, None] * plans).sum(0)
        a = plan[0].copy()
        d.ctrl[:] = a
        for _ in range(FRAME_SKIP):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        v = np.clip((d.subtree_com[body.root][0] - com0) / body.dt, -CLIP, CLIP)
        fell = body.fallen_now()
        total += v - CTRL_COST * float(a @ a) + (0.0 if fell else ALIVE)
        steps += 1
        if fell:
            break
        plan = np.concatenate([plan[1:], plan[-1:]], axis=0)  # shift: the plan's next step first
    return total, steps, d.subtree_com[body.root][0] - start


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("xml")
    p.add_argument("--samples", type=int, default=256)
    p.add_argument("--horizon", type=int, default=30, help="control steps a plan looks ahead")
    p.add_argument("--steps", type=int, default=250, help="control steps of the episode")
    p.add_argument("--sigma", type=float, default=0.5, help="the sampling noise's std")
    p.add_argument("--temperature", type=float, default=0.05, help="MPPI's, in units of the returns' std")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    body = Body(args.xml)
    t0 = time.time()
    ret, steps, dist = episode(body, args)
    print(json.dumps({
        "xml": args.xml, "samples": args.samples, "horizon": args.horizon, "seed": args.seed,
        "return": round(ret, 1), "steps": steps, "distance": round(dist, 2),
        "planner_env_steps": args.samples * args.horizon * steps, "secs": round(time.time() - t0, 1),
    }), flush=True)


if __name__ == "__main__":
    main()
