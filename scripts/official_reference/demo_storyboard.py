"""Writes examples/official/kick_demo.json: the official demo's synthetic storyboard
(demo_kp_traj_2d.py) as a storyboard of ours. The demo reads the first 35 frames of
`joints_3d_gt` of its demo/kick.pkl, centres them on the first frame's root in x and z, views
them through its camera R = Rx(20°)·Ry(30°) (orthographic), and gives the left foot's path
(joint 10) over those frames and the first frame's pose as the keypose, with the caption
"a person kicks.". Here the view is drawn on a 512 × 512 canvas at the default scale (the
height spans 2.5 m), y downwards, the pelvis of the first frame at (256, 300).

    OFFICIAL_SRC=/path/to/Sketch2Animation python scripts/official_reference/demo_storyboard.py OUT.json
"""
import json
import os
import pickle
import sys

import numpy as np

from camera import rotation

NAMES = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
         "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
         "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
         "left_wrist", "right_wrist"]
PITCH, YAW, FRAMES = 20.0, 30.0, 35
CANVAS, PIXELS_PER_METRE, ORIGIN = 512, 512 / 2.5, (256.0, 300.0)


def main(out):
    with open(os.path.join(os.environ["OFFICIAL_SRC"], "demo", "kick.pkl"), "rb") as f:
        demo = pickle.load(f)
    joints = np.asarray(demo["joints_3d_gt"], dtype=np.float64)[:FRAMES].copy()
    joints[..., 0] -= joints[0, 0, 0]
    joints[..., 2] -= joints[0, 0, 2]
    view = joints @ rotation(PITCH, YAW).T
    root = view[0, 0]

    def pixel(p):
        return [round(ORIGIN[0] + (p[0] - root[0]) * PIXELS_PER_METRE, 1),
                round(ORIGIN[1] - (p[1] - root[1]) * PIXELS_PER_METRE, 1)]

    frame = {
        "action": "kick",
        "canvas": {"width": CANVAS, "height": CANVAS},
        "keypose": {name: pixel(view[0, j]) for j, name in enumerate(NAMES)},
        "keypose_at": "start",
        "trajectories": [{"joint": "left_foot", "points": [pixel(p) for p in view[:, 10]],
                          "span": "clip"}],
        "frames": FRAMES,
        "camera": {"pitch_deg": PITCH, "yaw_deg": YAW, "scale": 1},
        "seed": 1234,
    }
    with open(out, "w") as f:
        json.dump({"frames": [frame]}, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main(sys.argv[1])
