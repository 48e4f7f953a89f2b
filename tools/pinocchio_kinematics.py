#!/usr/bin/env python3
"""Reference forward kinematics and Jacobians of fixtures/urdf/heap.urdf from Pinocchio.

Set-up (not committed; any venv works):
    python3 -m venv /tmp/pinvenv && /tmp/pinvenv/bin/pip install -r tools/requirements-heap.txt
Run from the repository root:
    /tmp/pinvenv/bin/python tools/pinocchio_kinematics.py

Writes fixtures/reference/heap_kinematics.json:
  * "joint_names": independent joint coordinates in Pinocchio's q order (the mimic jaw
    `jaw_right` is loaded with mimic=True, so it is NOT a coordinate: Pinocchio evaluates
    q_jaw_right = multiplier * q_jaw_left + offset itself);
  * 50 configurations drawn with numpy's PCG64 generator (seed 20210)
    uniformly inside the joint limits; for each: "q" (by joint name), "placements" of every
    URDF link (Pinocchio BODY frames; for a moving joint the child link frame equals the joint
    frame), as translation [x,y,z] + rotation matrix (row-major 3x3);
  * "jacobians": 6 x nv frame Jacobians in pin.LOCAL_WORLD_ALIGNED (rows: linear velocity of
    the frame origin, then angular velocity, both in world/base_link axes; columns by
    "joint_names") for gripper_tcp and jaw_right_tip (the latter exercises the mimic column);
  * "timing_us": Pinocchio's own median time per call on this machine.
"""
import json
import pathlib
import time

import numpy as np
import pinocchio as pin

ROOT = pathlib.Path(__file__).resolve().parents[1]
URDF = ROOT / "fixtures" / "urdf" / "heap.urdf"
OUT = ROOT / "fixtures" / "reference" / "heap_kinematics.json"
SEED = 20210
N_CONFIGS = 50
JAC_FRAMES = ["gripper_tcp", "jaw_right_tip"]


def median_us(fn, reps=20000):
    samples = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        samples.append((time.perf_counter() - t0) / reps * 1e6)
    return float(np.median(samples))


def main():
    model = pin.buildModelFromUrdf(str(URDF), mimic=True)
    data = model.createData()
    # independent coordinates: every joint with nq > 0 that is not a mimic
    names, idx_q, lower, upper = [], [], [], []
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        if j.nq == 0:
            continue
        names.append(model.names[jid])
        idx_q.append(j.idx_q)
        lower.append(model.lowerPositionLimit[j.idx_q])
        upper.append(model.upperPositionLimit[j.idx_q])
    assert model.nq == len(names), (model.nq, names)
    rng = np.random.Generator(np.random.PCG64(SEED))
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    configs = []
    for _ in range(N_CONFIGS):
        q = np.zeros(model.nq)
        for k, iq in enumerate(idx_q):
            q[iq] = rng.uniform(lower[k], upper[k])
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        placements = {}
        for name in links:
            m = data.oMf[model.getFrameId(name, pin.FrameType.BODY)]
            placements[name] = {
                "translation": m.translation.tolist(),
                "rotation": m.rotation.reshape(-1).tolist(),
            }
        jac = {}
        for name in JAC_FRAMES:
            fid = model.getFrameId(name)
            jm = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            # columns in idx_v order; report them in "joint_names" order
            cols = [model.joints[model.getJointId(n)].idx_v for n in names]
            jac[name] = [[float(jm[r, c]) for c in cols] for r in range(6)]
        configs.append({
            "q": {n: float(q[iq]) for n, iq in zip(names, idx_q)},
            "placements": placements,
            "jacobians": jac,
        })

    q0 = pin.neutral(model)
    tcp = model.getFrameId("gripper_tcp")

    def fk_frames():
        pin.forwardKinematics(model, data, q0)
        pin.updateFramePlacements(model, data)

    def fk_jac():
        pin.computeJointJacobians(model, data, q0)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, tcp, pin.LOCAL_WORLD_ALIGNED)

    timing = {
        "forwardKinematics+updateFramePlacements": median_us(fk_frames),
        "computeJointJacobians+updateFramePlacements+getFrameJacobian": median_us(fk_jac),
        "note": "Python-bound calls, median of 5 x 20000; includes binding overhead",
    }
    out = {
        "generator": "tools/pinocchio_kinematics.py",
        "pinocchio_version": pin.__version__,
        "urdf": "fixtures/urdf/heap.urdf",
        "seed": SEED,
        "mimic": "buildModelFromUrdf(mimic=True): jaw_right = 1.0 * jaw_left + 0.0, not a coordinate",
        "jacobian_reference_frame": "LOCAL_WORLD_ALIGNED; rows [v_x v_y v_z w_x w_y w_z]",
        "joint_names": names,
        "lower": [float(x) for x in lower],
        "upper": [float(x) for x in upper],
        "configs": configs,
        "timing_us": timing,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {OUT} ({len(configs)} configs, joints {names}); timing {timing}")


if __name__ == "__main__":
    main()
