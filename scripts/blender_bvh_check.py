"""Imports an `s2a animate` output's animation.bvh into Blender and compares every bone head, on
every frame, with animation.joints.npy. Run by scripts/blender_check.sh:

    blender --background --factory-startup --python scripts/blender_bvh_check.py -- DIR

Prints one JSON line: bones, frames, and the largest distance in millimetres under Blender's
default axis conversion of the importer (BVH y up → Blender z up: (x, y, z) → (x, −z, y)).
"""
import ast
import builtins
import json
import math
import struct
import sys

import bpy


def read_joints(path):
    """A little-endian float32 .npy of shape (T, 22, 3), without NumPy (Blender may lack it)."""
    with open(path, "rb") as f:
        data = f.read()
    header_len = struct.unpack("<H", data[8:10])[0]
    header = ast.literal_eval(data[10:10 + header_len].decode("latin1"))
    assert header["descr"] == "<f4" and not header["fortran_order"], header
    t, j, c = header["shape"]
    values = struct.unpack(f"<{t * j * c}f", data[10 + header_len:])
    return [[values[(k * j + i) * c:(k * j + i + 1) * c] for i in range(j)] for k in range(t)]


# Debian's Blender 3.4.1 BVH importer opens files with mode "rU", which Python 3.11 no longer
# accepts; mapping it to "r" lets the stock importer run unchanged.
_open = builtins.open
builtins.open = lambda file, mode="r", *a, **k: _open(file, mode.replace("U", ""), *a, **k)

out = sys.argv[sys.argv.index("--") + 1]
joints = read_joints(f"{out}/animation.joints.npy")
names = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
         "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
         "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
         "left_wrist", "right_wrist"]
bpy.ops.import_anim.bvh(filepath=f"{out}/animation.bvh", global_scale=1.0, frame_start=1,
                        use_fps_scale=False, update_scene_fps=True, update_scene_duration=True,
                        rotate_mode="NATIVE")
arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
scene = bpy.context.scene
worst = 0.0
for t, pose in enumerate(joints):
    scene.frame_set(t + 1)
    for j, name in enumerate(names):
        head = arm.matrix_world @ arm.pose.bones[name].head
        x, y, z = pose[j]
        worst = max(worst, math.dist(tuple(head), (x, -z, y)))
print(json.dumps({"bones": len(arm.pose.bones), "frames": len(joints),
                  "scene_fps": scene.render.fps, "max_error_mm": 1000.0 * worst}))
