"""onejoc-part show: the report's sensorless drawing follows the plan, the files are written, bad input exits 2."""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from onejoc_ros.cad import cli as part_cli
from onejoc_ros.cad.report import DESIGN_MODULE, design_verdict, sensorless_trajectories, write_report
from onejoc_ros.mechanics import part_from_dict, push_function, stable_edges
from onejoc_ros.mechanics.random_parts import KINDS, random_part
from onejoc_ros.planning.backchain import BackchainError, backchain

PARTS = Path(__file__).resolve().parent.parent / "config" / "parts"


def _on(values: np.ndarray, targets, tol: float = 1e-6) -> bool:
    return all(min(abs(math.remainder(v - t, 2 * math.pi)) for t in targets) <= tol for v in values)


def test_every_initial_orientation_converges_stage_by_stage_to_the_final_ones():
    rng = np.random.default_rng(11)
    checked = 0
    for i in range(3 * len(KINDS)):
        part = part_from_dict(random_part(rng, KINDS[i % len(KINDS)]))
        pf = push_function(part)
        try:
            plan = backchain(pf)
        except BackchainError:
            continue
        tr = sensorless_trajectories(pf, plan.push_angles, samples=180)
        assert tr.shape == (180, len(plan.push_angles) + 2)
        normals = [e.normal for e in stable_edges(part)]
        # after the catch every orientation rests on a stable edge
        assert _on(tr[:, 1], normals)
        # the number of possible orientations never grows, and ends on the plan's final orientations
        counts = [len(np.unique(np.round(tr[:, k], 6))) for k in range(1, tr.shape[1])]
        assert all(b <= a for a, b in zip(counts, counts[1:])), counts
        assert _on(tr[:, -1], plan.final_orientations)
        assert counts[-1] == len(plan.final_orientations)
        checked += 1
    assert checked >= 2 * len(KINDS)


def test_design_verdict_is_the_design_modules_for_the_cell(tmp_path):
    """The report's verdict is onejoc-plan design's: for the default sensorless cell (the same text as
    planning.design gives), and for a --cell in its mode (a fence too short: the change that feeds the part)."""
    from dataclasses import replace

    import yaml

    from onejoc_ros.cell import default_cell
    from onejoc_ros.mechanics import load_part
    from onejoc_ros.planning import design as D
    assert importlib.util.find_spec(DESIGN_MODULE) is not None      # it exists now: the report must use it
    part = load_part(PARTS / "right_triangle.yaml")
    want = D.verdict_text(D.design(part, default_cell(sensorless=True), "sensorless"))
    assert design_verdict(PARTS / "right_triangle.yaml") == f"design verdict (onejoc-plan design, exit 0):\n{want}"
    assert "feeds the part as it is" in want
    cell = default_cell(sensorless=True)
    short = replace(cell, name="short", fence=replace(cell.fence, length=0.07))
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(short.to_dict()))
    out = tmp_path / "short.png"
    rep = write_report(PARTS / "right_triangle.yaml", out, cell_path=path, html_page=True)
    head, _, want = rep.design.partition("\n")
    assert head == "design verdict (onejoc-plan design, exit 0):"    # a change was found
    assert "cell 'short' does not feed the part (sensorless)" in want and "fence.length 70.0 mm ->" in want
    assert "fence too short" in want                                 # the refusal of this cell, not the default's
    assert set(want.splitlines()[:4]) <= set(rep.summary)      # drawn on the PNG's summary
    page = out.with_suffix(".html").read_text()
    assert "Design verdict" in page and "fence.length 70.0 mm -&gt;" in page


def test_report_of_a_part_png_and_html(tmp_path, capsys):
    out = tmp_path / "r" / "report.png"
    assert part_cli.main(["show", str(PARTS / "right_triangle.yaml"), "-o", str(out), "--html"]) == 0
    text = capsys.readouterr().out
    assert "sensorless plan" in text and "sensor-based plan" in text
    assert "design verdict (onejoc-plan design, exit 0):" in text and "feeds the part as it is" in text
    import matplotlib.image as mpimg
    img = mpimg.imread(out)
    assert img.shape[0] > 800 and img.shape[1] > 800
    page = out.with_suffix(".html").read_text()
    assert "data:image/png;base64," in page and "Stable edges" in page and "Sensorless plan" in page


def test_report_keeps_a_refused_plan_as_its_reason(tmp_path, monkeypatch):
    """A planner that refuses the part is drawn as its reason (and the push plan alone), not an error."""
    import onejoc_ros.planning.sensor_based as sb
    import onejoc_ros.planning.sensorless as sl

    def refuse(*_a, **_k):
        raise sl.PlanningError("tilt limits below 5 deg for a 15 mm stop")

    monkeypatch.setattr(sl, "plan_sensorless", refuse)
    monkeypatch.setattr(sb, "plan_with_context", lambda *a, **k: (_ for _ in ()).throw(
        sb.PlanningError("start pose too close to the pivot")))
    out = tmp_path / "refused.png"
    rep = write_report(PARTS / "rectangle.yaml", out)
    assert rep.sensorless is None and "tilt limits below 5 deg" in rep.sensorless_error
    assert "the push plan alone" in rep.sensorless_error
    assert rep.sensor_based is None and "too close to the pivot" in rep.sensor_based_error
    # the push plan alone still orients the rectangle up to its symmetry: two final orientations
    assert len(np.unique(np.round(rep.trajectories[:, -1], 6))) == 2
    assert out.stat().st_size > 10000
    assert any("refused: tilt limits" in line for line in rep.summary)


@pytest.mark.parametrize("argv, message", [
    (["show", "missing.yaml", "-o", "x.png"], "cannot read part file"),
    (["show", str(PARTS / "rectangle.yaml"), "-o", "x.pdf"], "must name a .png"),
    (["show", str(PARTS / "rectangle.yaml"), "--cell", "nope.yaml", "-o", "x.png"], "nope.yaml"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    argv = [a if not a.endswith((".png", ".pdf")) else str(tmp_path / a) for a in argv]
    assert part_cli.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
