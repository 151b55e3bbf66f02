"""Render what the Foxglove layout (config/foxglove/onejoc_feed_layout.json) shows for a recorded bag, with
matplotlib: the markers (top view of the belt frame), the camera image, the fence angle and the part pose
over time, at one instant of the bag.

    python -m onejoc_ros.viz.render_bag BAG_DIR -o docs/foxglove_view.png [--time T]

``--time``: seconds from the bag's start (default: the middle of the first primitive the feed state reports).
The bag is read with rosbags and the project's message definitions (``recording/bag.py``).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_bag(path: str | Path, topics: Sequence[str]) -> dict[str, list[tuple[float, object]]]:
    """(time s, decoded message) per topic, in time order."""
    from rosbags.rosbag2 import Reader

    from onejoc_ros.recording.bag import project_typestore
    store = project_typestore()
    out: dict[str, list] = {t: [] for t in topics}
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, t, raw in reader.messages(connections=conns):
            out[conn.topic].append((t * 1e-9, store.deserialize_cdr(raw, conn.msgtype)))
    return out


def _at(series: list, t: float):
    best = None
    for ts, m in series:
        if ts <= t:
            best = m
        else:
            break
    return best


def render(bag: str | Path, output: str | Path, at: float | None = None) -> Path:
    topics = ["/viz/markers", "/camera/image_raw", "/joint_states", "/fence/command", "/part/pose",
              "/sim/ground_truth"]
    data = read_bag(bag, topics)
    starts = [s[0][0] for s in data.values() if s]
    if not starts:
        raise ValueError(f"{bag}: none of {', '.join(topics)} was recorded")
    t0 = min(starts)
    if at is None:
        busy = [ts for ts, m in data["/viz/markers"] if any(k.ns == "state" and "primitive" in k.text
                                                            for k in m.markers)]
        at = (busy[len(busy) // 2] - t0) if busy else 0.5 * (max(s[-1][0] for s in data.values() if s) - t0)
    t = t0 + at
    fig = plt.figure(figsize=(14, 9))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.1, 1])
    ax = fig.add_subplot(gs[0, 0])
    markers = _at(data["/viz/markers"], t)
    ax.set_facecolor("#1c1c1c")
    if markers is not None:
        for m in markers.markers:
            col = (m.color.r, m.color.g, m.color.b, max(m.color.a, 0.1))
            pts = np.array([(p.x, p.y) for p in m.points]) if len(m.points) else np.zeros((0, 2))
            if m.type == 4 and len(pts):        # LINE_STRIP
                ax.plot(pts[:, 0], pts[:, 1], color=col, lw=max(1.0, m.scale.x * 400))
            elif m.type == 5 and len(pts):      # LINE_LIST
                for a, b in zip(pts[0::2], pts[1::2]):
                    ax.plot([a[0], b[0]], [a[1], b[1]], color=col, lw=max(1.0, m.scale.x * 400))
            elif m.type == 11 and len(pts):     # TRIANGLE_LIST
                for k in range(0, len(pts) - 2, 3):
                    ax.fill(pts[k:k + 3, 0], pts[k:k + 3, 1], color=col, lw=0)
            elif m.type == 9:                   # TEXT_VIEW_FACING
                ax.text(m.pose.position.x, m.pose.position.y, m.text, color="w", fontsize=8, va="top")
    ax.set_aspect("equal")
    ax.set_xlim(-0.1, 0.35)
    ax.set_ylim(-0.1, 0.45)
    ax.set_title(f"3D panel: /viz/markers (frame belt, top view) at t = {at:.1f} s")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax2 = fig.add_subplot(gs[0, 1])
    img = _at(data["/camera/image_raw"], t)
    if img is not None:
        ax2.imshow(np.frombuffer(bytes(img.data), np.uint8).reshape(img.height, img.step)[:, :img.width],
                   cmap="gray", vmin=0, vmax=255)
    ax2.set_title("Image panel: /camera/image_raw (recorded 1 per s)")
    ax2.set_axis_off()
    ax3 = fig.add_subplot(gs[1, 0])
    js = data["/joint_states"]
    if js:
        ax3.plot([ts - t0 for ts, _ in js], [m.position[0] for _, m in js], label="/joint_states.position[0]")
    cmd = data["/fence/command"]
    if cmd:
        ax3.plot([ts - t0 for ts, _ in cmd], [m.position for _, m in cmd], "--", label="/fence/command.position")
    ax3.axvline(at, color="k", lw=0.8)
    ax3.set_title("Plot panel: fence angle (rad)")
    ax3.set_xlabel("bag time (s)")
    ax3.legend(fontsize=8)
    ax3.grid(alpha=0.3)
    ax4 = fig.add_subplot(gs[1, 1])
    for topic, field, style in (("/part/pose", "x", "-"), ("/part/pose", "y", "-"), ("/part/pose", "theta", "-"),
                                ("/sim/ground_truth", "theta", ":")):
        s = data[topic]
        if s:
            ax4.plot([ts - t0 for ts, _ in s], [getattr(m, field) for _, m in s], style, label=f"{topic}.{field}")
    ax4.axvline(at, color="k", lw=0.8)
    ax4.set_title("Plot panel: part pose (m, rad)")
    ax4.set_xlabel("bag time (s)")
    ax4.legend(fontsize=8)
    ax4.grid(alpha=0.3)
    fig.tight_layout()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=80)
    plt.close(fig)
    return output


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="render_bag", description=__doc__.split("\n\n")[0])
    p.add_argument("bag")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--time", type=float, default=None, help="s from the bag's start")
    args = p.parse_args(argv)
    try:
        print(f"wrote {render(args.bag, args.output, args.time)}")
    except (ValueError, OSError) as exc:
        print(f"render_bag: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
