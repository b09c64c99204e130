"""Planar poses and the rest-pose rule, written here apart from umbmark:
a rest's pose is the median of its ground-truth samples (x, y and heading
each by their median, in the frame of the first sample). Poses are
(x, y, heading) tuples."""
import math


def relative(a, b):
    """b in the frame of a."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(a[2]), math.sin(a[2])
    return (c * dx + s * dy, -s * dx + c * dy, math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2])))


def compose(a, b):
    """b, given in the frame of a, in a's parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def median(values):
    values = sorted(values)
    n = len(values)
    return values[n // 2] if n % 2 else 0.5 * (values[n // 2 - 1] + values[n // 2])


def rest_pose(poses, first, last):
    """The median pose of the (time_ns, pose) samples from first to last,
    both included."""
    rest = [p for t, p in poses if first <= t <= last]
    local = [relative(rest[0], p) for p in rest]
    return compose(rest[0], tuple(median([p[i] for p in local]) for i in range(3)))


def absolute(poses, lap):
    """The pose at rest after a report's lap, in the frame of the pose at
    rest before it."""
    return relative(rest_pose(poses, lap["rest_before_ns"], lap["start_time_ns"]),
                    rest_pose(poses, lap["end_time_ns"], lap["rest_after_ns"]))
