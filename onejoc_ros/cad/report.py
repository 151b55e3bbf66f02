"""``onejoc-part show``: a one-page report of a part (PNG, optionally an HTML page around it).

Panels: the outline with its convex hull, centre of mass and stable edges (index = the planners' and
``--goal-edge``'s); the radius function r(phi) with the stable edges at its local minima; the push
function; the sensorless plan drawn as Goldberg (and the 1JOC paper's Figure 7) draw it: every initial
orientation (a dense sample of contact directions over one turn) followed stage by stage, after the
initial catch and after each push, until all end on the final orientation(s); the sensor-based plan's
primitives (fence angle over time, and the part where each primitive leaves it); and the verdict of
``onejoc-plan design`` (can this cell feed the part, else the smallest cell change that would): for the
``--cell`` given, in its mode, else for the default sensorless cell ("design verdict: not available" when
the design module is absent). The HTML page has the whole verdict; the PNG its first lines.

A planner that refuses the part in the cell is part of the report (its reason is printed in the panel),
not an error of the command; a bad part or cell file is (exit 2).
"""
from __future__ import annotations

import base64
import contextlib
import html
import importlib.util
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DESIGN_MODULE = "onejoc_ros.planning.design"
SAMPLES = 360  # initial orientations drawn in the sensorless panel


@dataclass
class Report:
    files: list[Path] = field(default_factory=list)
    summary: list[str] = field(default_factory=list)
    sensorless: object = None          # SensorlessPlan or None
    sensorless_error: str = ""
    sensor_based: object = None        # Plan or None
    sensor_based_error: str = ""
    design: str = ""
    trajectories: np.ndarray | None = None   # SAMPLES x (stages + 2) orientations of the sensorless panel, rad
    part: object = None
    sensor_based_ctx: object = None    # its FeedContext
    sensor_based_start: tuple = ()     # (start edge index, start pose)


def design_verdict(part_path: str | Path, cell_path: str | Path | None = None) -> str:
    """The output of ``onejoc-plan design PART.yaml [--mode M --cell CELL.yaml]`` (the cell's own mode:
    sensorless for a centre-pivot fence), or 'design verdict: not available' when the design module does not
    exist."""
    if importlib.util.find_spec(DESIGN_MODULE) is None:
        return "design verdict: not available"
    from onejoc_ros.cli import main as plan_main
    argv = ["design", str(part_path)]
    if cell_path is not None:
        from onejoc_ros.cell import load_cell
        mode = "sensorless" if load_cell(cell_path).sensorless else "sensor_based"
        argv += ["--mode", mode, "--cell", str(cell_path)]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = plan_main(argv)
        except SystemExit as exc:  # argparse: no such subcommand or bad arguments
            rc = exc.code
    text = (out.getvalue().strip() or err.getvalue().strip())
    return f"design verdict (onejoc-plan design, exit {rc}):\n{text}" if text else f"design verdict: exit {rc}"


def _edge_index_of(edges, normal: float) -> int | None:
    if not math.isfinite(normal):
        return None
    d = [abs(math.remainder(e.normal - normal, 2 * math.pi)) for e in edges]
    i = int(np.argmin(d))
    return i if d[i] < 1e-6 else None


def sensorless_trajectories(pf, push_angles, samples: int = SAMPLES) -> np.ndarray:
    """Contact directions (rad, [0, 2pi)) of ``samples`` initial orientations: column 0 the initial one,
    column 1 after the catch, column k + 1 after stage k (``backchain.run_plan`` stage by stage)."""
    from onejoc_ros.planning.backchain import run_plan
    phi = (np.arange(samples) + 0.5) * (2 * math.pi / samples)
    cols = [phi, run_plan(pf, [], phi)]
    for k in range(1, len(push_angles) + 1):
        cols.append(run_plan(pf, list(push_angles[:k]), phi))
    return np.column_stack(cols)


def build_report(part_path: str | Path, cell_path: str | Path | None = None) -> tuple[Report, object, dict]:
    """Plans and numbers of the report (no drawing): the part, the cells, both planners, the verdict."""
    from onejoc_ros.cell import default_cell, load_cell
    from onejoc_ros.mechanics import load_part, push_function, stable_edges
    from onejoc_ros.planning.backchain import BackchainError, backchain_part

    part = load_part(part_path)
    cells = {"sensorless": default_cell(sensorless=True), "sensor_based": default_cell()}
    if cell_path is not None:
        c = load_cell(cell_path)
        cells["sensorless" if c.sensorless else "sensor_based"] = c
    rep = Report(part=part)
    pf = push_function(part)
    edges = stable_edges(part)
    # sensorless: the cell-checked plan, else the pure push plan (with the cell's reason)
    push_angles: tuple[float, ...] = ()
    try:
        from onejoc_ros.planning.sensorless import plan_sensorless
        rep.sensorless = plan_sensorless(part, cells["sensorless"])
        push_angles = rep.sensorless.backchain.push_angles
    except ValueError as exc:
        rep.sensorless_error = " ".join(str(exc).split())
        try:
            push_angles = backchain_part(part).push_angles
            rep.sensorless_error += " (drawn: the push plan alone, without the cell)"
        except BackchainError as exc2:
            rep.sensorless_error += f"; no push plan either: {exc2}"
    rep.trajectories = sensorless_trajectories(pf, push_angles)
    # sensor-based: from the stable edge after the default goal edge, at that edge's default radius
    try:
        from onejoc_ros.planning.primitives import FeedContext
        from onejoc_ros.planning.sensor_based import default_goal_edge, default_goal_radius, plan_with_context
        ctx = FeedContext(part, cells["sensor_based"])
        goal = default_goal_edge(ctx)
        start_edge = (goal + 1) % ctx.k
        start = ctx.pose(start_edge, default_goal_radius(ctx, start_edge), 0.0)
        rep.sensor_based = plan_with_context(ctx, start, goal_edge=goal)
        rep.sensor_based_ctx = ctx
        rep.sensor_based_start = (start_edge, start)
    except ValueError as exc:
        rep.sensor_based_error = " ".join(str(exc).split())
    rep.design = design_verdict(part_path, cell_path)
    deg = math.degrees
    rep.summary.append(f"part {part.name}: {len(part.vertices)} vertices, outline area {part.area * 1e6:.5g} mm^2, "
                       f"{len(edges)} stable edge(s), push-function period {deg(pf.period):.1f} deg")
    if rep.sensorless is not None:
        sp = rep.sensorless
        rep.summary.append(f"sensorless plan ({cells['sensorless'].name}): {len(sp.stages)} stage(s), push angles "
                           f"[{', '.join(f'{deg(a):.1f}' for a in push_angles)}] deg, {sp.duration:.2f} s")
    else:
        rep.summary.append(f"sensorless plan: refused: {rep.sensorless_error}")
    if rep.sensor_based is not None:
        p = rep.sensor_based
        rep.summary.append(f"sensor-based plan ({cells['sensor_based'].name}) from edge {rep.sensor_based_start[0]}: "
                           f"{', '.join(x.type for x in p.primitives) or 'no primitive'}; {p.duration:.2f} s")
    else:
        rep.summary.append(f"sensor-based plan: refused: {rep.sensor_based_error}")
    rep.summary.extend(rep.design.splitlines()[:8])
    return rep, part, cells


def _outline_panel(ax, part, edges) -> None:
    from onejoc_ros.mechanics import metastable_edges
    v = np.vstack([part.vertices, part.vertices[:1]]) * 1e3
    h = np.vstack([part.hull, part.hull[:1]]) * 1e3
    ax.fill(v[:, 0], v[:, 1], color="#bcd", alpha=0.8, lw=1.5, ec="k")
    ax.plot(h[:, 0], h[:, 1], "k--", lw=0.8, label="convex hull (contact)")
    c = part.center_of_mass * 1e3
    ax.plot(*c, "r+", ms=14, mew=2, label="centre of mass")
    colors = plt.cm.tab10(np.arange(max(len(edges), 1)) % 10)
    span = part.size * 1e3
    for e, color in zip(edges, colors):
        p = e.endpoints * 1e3
        ax.plot(p[:, 0], p[:, 1], color=color, lw=4, solid_capstyle="butt")
        foot = e.foot * 1e3
        ax.plot([c[0], foot[0]], [c[1], foot[1]], color=color, lw=0.8, ls=":")
        n = np.array([math.cos(e.normal), math.sin(e.normal)])
        t = foot + n * 0.08 * span
        ax.text(t[0], t[1], str(e.index), color=color, ha="center", va="center", fontsize=11, weight="bold")
    for e in metastable_edges(part):
        p = e.endpoints * 1e3
        ax.plot(p[:, 0], p[:, 1], color="grey", lw=2, ls="-.")
    ax.set_aspect("equal")
    ax.margins(0.15)
    ax.set_xlabel("x (mm, part frame)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"{part.name}: outline, centre of mass, stable edges (index)")
    ax.legend(loc="best", fontsize=7)
    ax.grid(alpha=0.3)


def _radius_panel(ax, part, edges) -> None:
    from onejoc_ros.mechanics import radius
    phi = np.linspace(0, 2 * math.pi, 1441)
    ax.plot(np.degrees(phi), radius(part, phi) * 1e3, "k-", lw=1.2)
    colors = plt.cm.tab10(np.arange(max(len(edges), 1)) % 10)
    for e, color in zip(edges, colors):
        ax.plot(math.degrees(e.normal), e.distance * 1e3, "o", color=color, ms=8)
        ax.annotate(str(e.index), (math.degrees(e.normal), e.distance * 1e3), textcoords="offset points",
                    xytext=(0, -14), ha="center", color=color, weight="bold")
    ax.set_xlim(0, 360)
    ax.set_xticks(range(0, 361, 45))
    ax.set_xlabel("contact direction phi (deg, part frame)")
    ax.set_ylabel("radius r(phi) (mm)")
    ax.set_title("radius function: stable edges at its local minima")
    ax.grid(alpha=0.3)


def _push_panel(ax, pf) -> None:
    for s in pf.steps:
        ax.plot([math.degrees(s.lo), math.degrees(s.hi)], [math.degrees(s.orientation)] * 2, "b-", lw=2)
        ax.plot([math.degrees(s.hi)] * 2, [math.degrees(s.orientation), math.degrees(s.orientation)], "b")
    lo = math.degrees(pf.steps[0].lo)
    ax.plot([lo, lo + 360], [lo, lo + 360], color="grey", lw=0.6, ls=":")
    ax.set_xlabel("initial contact direction (deg)")
    ax.set_ylabel("final orientation (deg)")
    ax.set_title(f"push function (period {math.degrees(pf.period):.1f} deg)")
    ax.grid(alpha=0.3)


def _sensorless_panel(ax, rep: Report, pf) -> None:
    tr = np.degrees(rep.trajectories)
    n_cols = tr.shape[1]
    xs = np.arange(n_cols)
    colors = plt.cm.hsv(np.linspace(0, 1, tr.shape[0], endpoint=False))
    for row, color in zip(tr, colors):
        ax.plot(xs, row, "-", color=color, lw=0.6, alpha=0.5)
    for k in range(1, n_cols):
        vals = np.unique(np.round(tr[:, k], 6))
        ax.plot([k] * len(vals), vals, "ko", ms=5)
    if rep.sensorless is not None:
        angles = [s.push_angle for s in rep.sensorless.backchain.stages]
    else:
        angles = []
    labels = ["initial", "catch"] + [f"stage {k}\npush {math.degrees(a):.1f} deg" for k, a in enumerate(angles, 1)]
    if len(labels) < n_cols:
        labels += [f"stage {k}" for k in range(len(labels) - 1, n_cols)]
    ax.set_xticks(xs)
    ax.set_xticklabels(labels[:n_cols], fontsize=7)
    ax.set_ylim(-5, 365)
    ax.set_yticks(range(0, 361, 45))
    from onejoc_ros.mechanics import stable_edges
    for e in stable_edges(rep.part):   # the stable orientations, where the catch leaves every part
        ax.axhline(math.degrees(e.normal), color="grey", lw=0.5, ls="--")
        ax.text(n_cols - 1 + 0.08, math.degrees(e.normal), f"edge {e.index}", fontsize=7, va="center")
    ax.set_ylabel("orientation (contact direction, deg)")
    final = np.unique(np.round(tr[:, -1], 3))
    title = f"sensorless plan: {SAMPLES} initial orientations -> {len(final)} final"
    if rep.sensorless is None:
        title += "\n(refused in the cell: " + rep.sensorless_error[:90] + ("...)" if len(rep.sensorless_error) > 90 else ")")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)


def _sensor_based_panels(ax_q, ax_pose, rep: Report, part, cell) -> None:
    if rep.sensor_based is None:
        for ax in (ax_q, ax_pose):
            ax.text(0.5, 0.5, "sensor-based plan refused:\n" + _wrap(rep.sensor_based_error, 60), ha="center",
                    va="center", transform=ax.transAxes, fontsize=8)
            ax.set_axis_off()
        return
    from onejoc_ros.planning.plan import plan_trajectory
    from onejoc_ros.stack.plots import _fence_segment
    plan = rep.sensor_based
    ctx = rep.sensor_based_ctx
    traj = plan_trajectory(plan, cell, 0.0)
    ts = np.linspace(0.0, max(traj.duration, 1e-3), 600)
    q, _ = traj.sample(ts)
    ax_q.plot(ts, np.degrees(q), "k-", lw=1.5)
    colors = plt.cm.tab10(np.arange(max(len(plan.primitives), 1)) % 10)
    for i, (p, color) in enumerate(zip(plan.primitives, colors)):
        ax_q.axvspan(p.start_time, p.end_time, color=color, alpha=0.18)
        ax_q.text(p.start_time + p.duration / 2, ax_q.get_ylim()[1], f"{i}: {p.type}", rotation=90, va="top",
                  ha="center", fontsize=7)
    ax_q.set_xlabel("time (s)")
    ax_q.set_ylabel("fence angle (deg)")
    ax_q.set_title(f"sensor-based plan: {len(plan.primitives)} primitive(s), {plan.duration:.2f} s", fontsize=9)
    ax_q.grid(alpha=0.3)
    # where each primitive leaves the part
    edges = ctx.edges
    start_edge, start = rep.sensor_based_start
    poses = [(start, 0.0, "start", "grey")]
    for i, (p, color) in enumerate(zip(plan.primitives, colors)):
        j = _edge_index_of(edges, p.edge_after)
        qe = p.fence_angles[-1] if p.fence_angles else 0.0
        if j is None or not math.isfinite(p.radius_after):
            continue
        poses.append((ctx.pose(j, p.radius_after, qe), qe, f"{i}", color))
    for pose, qe, label, color in poses:
        poly = part.transformed(*pose) * 1e3
        ax_pose.fill(*np.vstack([poly, poly[:1]]).T, color=color, alpha=0.35, ec=color)
        seg = _fence_segment(cell, qe) * 1e3
        ax_pose.plot(seg[:, 0], seg[:, 1], color=color, lw=2, alpha=0.7)
        com = part.transformed(*pose, part.center_of_mass[None, :])[0] * 1e3
        ax_pose.text(com[0], com[1], label, fontsize=8, ha="center", va="center")
    ax_pose.plot([0], [0], "k+", ms=10)
    ax_pose.set_aspect("equal")
    ax_pose.set_xlabel("belt x (mm)")
    ax_pose.set_ylabel("belt y (mm)")
    gr = plan.goal_radius * 1e3
    ax_pose.set_title(f"part after each primitive (goal edge {_edge_index_of(edges, plan.goal_edge)} at "
                      f"{gr:.0f} mm)", fontsize=9)
    ax_pose.grid(alpha=0.3)


def _wrap(text: str, width: int) -> str:
    import textwrap
    return "\n".join(textwrap.wrap(text, width)) or text


def write_report(part_path: str | Path, output: str | Path, cell_path: str | Path | None = None,
                 html_page: bool = False) -> Report:
    """Draw the report into ``output`` (PNG) and, with ``html_page``, ``output`` with suffix .html."""
    from onejoc_ros.mechanics import push_function, stable_edges
    output = Path(output)
    if output.suffix.lower() != ".png":
        raise ValueError(f"-o must name a .png file, got {output}")
    rep, part, cells = build_report(part_path, cell_path)
    output.parent.mkdir(parents=True, exist_ok=True)
    edges = stable_edges(part)
    pf = push_function(part)
    text = "\n".join(_wrap(s, 170) for s in rep.summary)
    # the panels take 15 in; the summary (refusals, the design verdict) what its lines need (8 pt monospace)
    text_in = 0.6 + 0.14 * (text.count("\n") + 1)
    fig = plt.figure(figsize=(15, 15 + text_in))
    gs = fig.add_gridspec(4, 2, height_ratios=[1.2, 1, 1.1, 3.3 * text_in / 15])
    _outline_panel(fig.add_subplot(gs[0, 0]), part, edges)
    _radius_panel(fig.add_subplot(gs[0, 1]), part, edges)
    _push_panel(fig.add_subplot(gs[1, 0]), pf)
    _sensorless_panel(fig.add_subplot(gs[1, 1]), rep, pf)
    _sensor_based_panels(fig.add_subplot(gs[2, 0]), fig.add_subplot(gs[2, 1]), rep, part, cells["sensor_based"])
    ax_t = fig.add_subplot(gs[3, :])
    ax_t.set_axis_off()
    ax_t.text(0.0, 1.0, text, va="top", ha="left", family="monospace", fontsize=8, transform=ax_t.transAxes)
    fig.suptitle(f"onejoc-part show: {part.name}", fontsize=14)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    fig.savefig(output, dpi=80)
    plt.close(fig)
    rep.files.append(output)
    if html_page:
        page = output.with_suffix(".html")
        page.write_text(_html(rep, part, edges, pf, output), encoding="utf-8")
        rep.files.append(page)
    return rep


def _html(rep: Report, part, edges, pf, png: Path) -> str:
    deg = math.degrees
    img = base64.b64encode(png.read_bytes()).decode("ascii")
    rows = "".join(f"<tr><td>{e.index}</td><td>{deg(e.normal):.2f}</td><td>{e.distance * 1e3:.3f}</td>"
                   f"<td>{e.length * 1e3:.3f}</td></tr>" for e in edges)
    steps = "".join(f"<tr><td>{deg(s.lo):.2f}</td><td>{deg(s.hi):.2f}</td><td>{deg(s.orientation):.2f}</td></tr>"
                    for s in pf.steps)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(part.name)}</title>",
             "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
             "td,th{border:1px solid #aaa;padding:2px 8px;text-align:right}pre{background:#f4f4f4;padding:1em}</style>",
             f"</head><body><h1>Part {html.escape(part.name)}</h1>",
             "<pre>" + html.escape("\n".join(rep.summary)) + "</pre>",
             f"<img alt='report of {html.escape(part.name)}' style='max-width:100%' src='data:image/png;base64,{img}'>",
             "<h2>Stable edges</h2><table><tr><th>index</th><th>normal (deg)</th><th>distance (mm)</th>"
             f"<th>length (mm)</th></tr>{rows}</table>",
             "<h2>Push function</h2><table><tr><th>lo (deg)</th><th>hi (deg)</th><th>orientation (deg)</th></tr>"
             f"{steps}</table>",
             "<h2>Design verdict</h2><pre>" + html.escape(rep.design) + "</pre>"]
    if rep.sensorless is not None:
        st = "".join(f"<tr><td>{k}</td><td>{deg(s.tilt):.2f}</td><td>{deg(s.push_angle):.2f}</td>"
                     f"<td>{s.stop_side:+d}</td><td>{s.push_speed:.3f}</td></tr>"
                     for k, s in enumerate(rep.sensorless.stages, 1))
        parts.append("<h2>Sensorless plan</h2><table><tr><th>stage</th><th>tilt (deg)</th><th>push (deg)</th>"
                     f"<th>stop</th><th>push speed (rad/s)</th></tr>{st}</table>")
    if rep.sensor_based is not None:
        pr = "".join(f"<tr><td>{i}</td><td style='text-align:left'>{html.escape(p.type)}</td>"
                     f"<td>{p.start_time:.2f}</td><td>{p.duration:.2f}</td><td>{p.radius_after * 1e3:.1f}</td></tr>"
                     for i, p in enumerate(rep.sensor_based.primitives))
        parts.append("<h2>Sensor-based plan</h2><table><tr><th>#</th><th>type</th><th>start (s)</th>"
                     f"<th>duration (s)</th><th>radius after (mm)</th></tr>{pr}</table>")
    parts.append("</body></html>")
    return "\n".join(parts)


__all__ = ["DESIGN_MODULE", "Report", "build_report", "design_verdict", "sensorless_trajectories", "write_report"]
