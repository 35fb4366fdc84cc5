"""The official code's sketch camera: R = Rx(pitch) · Ry(yaw), orthographic (shared by the
reference scripts beside this file)."""
import numpy as np


def rotation(pitch, yaw):
    """R = Rx(pitch)·Ry(yaw) for angles in degrees, as the release's `project2D` builds it."""
    a, b = np.radians(pitch), np.radians(yaw)
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    return rx @ ry
