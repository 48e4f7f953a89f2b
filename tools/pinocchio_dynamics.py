#!/usr/bin/env python3
"""Reference rigid-body dynamics from Pinocchio for the sea-mpc tests.

Setup (once):   python3 -m venv /tmp/pinvenv && /tmp/pinvenv/bin/pip install pin example-robot-data
Regenerate:     /tmp/pinvenv/bin/python tools/pinocchio_dynamics.py

Writes fixtures/reference/sea_arm_dynamics.json and fixtures/reference/ur5_dynamics.json.
For 50 seeded configurations (numpy default_rng(seed)), each sample holds
  q, v, a, tau_in                 inputs (q uniform inside the joint limits, clipped to +-pi)
  rnea        = tau(q, v, a)      inverse dynamics, eq. 2.4 (gravity -9.81 z)
  crba        = M(q)              full symmetric mass matrix (row-major 6x6)
  aba         = ddq(q, v, tau_in) forward dynamics
  gravity     = g(q)
  coriolis    = b(q, v) = rnea(q, v, 0) - g(q)
  frames      = {link name: {"translation": [3], "rotation": [[3x3]] (row-major),
                 "jacobian": 6 x nv rows, "djacobian": 6 x nv rows}}
Frame convention: Pinocchio LOCAL_WORLD_ALIGNED, i.e. the frame's origin with the world's
axes; rows 0..3 are linear velocity of the frame origin, rows 3..6 angular velocity.
"djacobian" is getFrameJacobianTimeVariation in the same convention.
"""
import json
import os
import sys

import numpy as np
import pinocchio as pin

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
N_SAMPLES = 50


def rows(m):
    return [[float(x) for x in r] for r in np.asarray(m)]


def generate(urdf, out, seed):
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    rng = np.random.default_rng(seed)
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    body_frames = [f for f in model.frames if f.type == pin.FrameType.BODY]
    samples = []
    for _ in range(N_SAMPLES):
        q = rng.uniform(lo, hi)
        v = rng.uniform(-2.0, 2.0, model.nv)
        a = rng.uniform(-5.0, 5.0, model.nv)
        tau_in = rng.uniform(-10.0, 10.0, model.nv)
        tau = pin.rnea(model, data, q, v, a).copy()
        M = pin.crba(model, data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        ddq = pin.aba(model, data, q, v, tau_in).copy()
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        b = pin.rnea(model, data, q, v, np.zeros(model.nv)) - g
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        frames = {}
        for f in body_frames:
            fid = model.getFrameId(f.name)
            oMf = data.oMf[fid]
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            dJ = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            frames[f.name] = {
                "translation": [float(x) for x in oMf.translation],
                "rotation": rows(oMf.rotation),
                "jacobian": rows(J),
                "djacobian": rows(dJ),
            }
        samples.append({
            "q": q.tolist(), "v": v.tolist(), "a": a.tolist(), "tau_in": tau_in.tolist(),
            "rnea": tau.tolist(), "crba": rows(M), "aba": ddq.tolist(),
            "gravity": g.tolist(), "coriolis": b.tolist(), "frames": frames,
        })
    doc = {
        "generator": "tools/pinocchio_dynamics.py",
        "pinocchio_version": pin.__version__,
        "urdf": os.path.relpath(urdf, ROOT),
        "seed": seed,
        "gravity": [float(x) for x in model.gravity.linear],
        "joint_names": [n for n in model.names[1:]],
        "frame_convention": "LOCAL_WORLD_ALIGNED; rows 0..3 linear, 3..6 angular",
        "samples": samples,
    }
    with open(out, "w") as fh:
        json.dump(doc, fh, indent=None, separators=(",", ":"))
        fh.write("\n")
    print(f"wrote {out}: {N_SAMPLES} samples, nq={model.nq}, frames={len(body_frames)}", file=sys.stderr)


if __name__ == "__main__":
    ref = os.path.join(ROOT, "fixtures", "reference")
    os.makedirs(ref, exist_ok=True)
    generate(os.path.join(ROOT, "fixtures/urdf/sea_arm.urdf"), os.path.join(ref, "sea_arm_dynamics.json"), 3)
    generate(os.path.join(ROOT, "fixtures/urdf/ur5.urdf"), os.path.join(ref, "ur5_dynamics.json"), 5)
