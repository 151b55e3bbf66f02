"""onejoc-plan feed: table, --json object, exit code 2 with one line on bad input."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TRI = str(ROOT / "config/parts/right_triangle.yaml")
# the right triangle resting on its 60 mm leg (normal 270 deg) with the foot 130 mm from the pivot:
# centre of mass (20, 13.33) mm in the part frame, so the part frame origin is at x = 0.11, y = 0
START = ["0.11", "0.0", "0.0"]
# the same triangle on its 40 mm leg (normal 180 deg, the part turned by +90 deg): the leg lies on y = 0 over
# x in [origin - 40 mm, origin], the centre of mass at origin - 13.33 mm: foot 200 mm out for origin 0.21333
START_LEG40 = ["0.2133333333", "0.0", str(math.pi / 2)]


def run(*args):
    return subprocess.run([sys.executable, "-m", "onejoc_ros.cli", "feed", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)


@pytest.fixture(scope="module")
def feed_json():
    """One planning subprocess for the module (a one-turn case, cheap): the JSON output."""
    r = run(TRI, "--start", *START_LEG40, "--json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_feed_json_object(feed_json):
    d = feed_json
    assert set(d) >= {"primitives", "goal_edge", "goal_radius", "duration"}
    assert d["goal_edge"] == 0          # the hypotenuse: the fixed default goal of this part and cell
    prims = d["primitives"]
    assert prims and {p["type"] for p in prims} <= {"stable_push", "turn", "jog_in", "jog_out", "convergent_turn"}
    assert "turn" in {p["type"] for p in prims}
    for p in prims:
        assert set(p) >= {"type", "parameters", "edge_before", "edge_after", "radius_before", "radius_after",
                          "fence_angles", "duration"}
        assert all(isinstance(a, float) for a in p["fence_angles"])
    assert prims[0]["radius_before"] == pytest.approx(0.2)
    assert prims[0]["edge_before"] == pytest.approx(math.pi)
    assert prims[-1]["edge_after"] == pytest.approx(math.atan2(60, 40))
    assert prims[-1]["radius_after"] == pytest.approx(d["goal_radius"], abs=1e-3)
    assert d["duration"] == pytest.approx(sum(p["duration"] for p in prims))
    for a, b in zip(prims, prims[1:]):
        assert b["edge_before"] == a["edge_after"] and b["radius_before"] == a["radius_after"]


def test_feed_table(capsys):
    """The table, in-process and cheap: the triangle already on its hypotenuse (normal 56.3 deg, 200 mm out),
    brought to 150 mm by inward jogs."""
    from onejoc_ros.cli import main
    from onejoc_ros.mechanics import load_part
    from onejoc_ros.planning.primitives import FeedContext
    from onejoc_ros.cell import default_cell
    x, y, th = FeedContext(load_part(TRI), default_cell()).pose(0, 0.2, 0.0)
    assert main(["feed", TRI, "--start", str(x), str(y), str(th), "--goal-edge", "0", "--goal-radius", "0.15"]) == 0
    out = capsys.readouterr().out
    assert "goal edge 0" in out and "radius 150.0 mm" in out and "jog_in" in out and "200.0->" in out


@pytest.mark.parametrize("args, words", [
    ([TRI, "--start", "0.11", "0.05", "0.0"], "not resting on the fence"),
    ([TRI, "--start", *START, "--goal-edge", "9"], "does not exist"),
    ([TRI, "--start", *START, "--goal-radius", "-1"], "goal-radius"),
    ([str(ROOT / "config/parts/nope.yaml"), "--start", *START], "nope.yaml"),
    ([TRI, "--start", *START, "--cell", str(ROOT / "config/cell_sensorless.yaml")], "sensorless"),
    ([TRI, "--start", "0.11", "0.0"], "start"),
])
def test_feed_bad_input_exits_2_with_one_line(args, words):
    r = run(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert words in r.stderr
    if "usage" not in r.stderr:
        assert len(lines) == 1


def test_feed_refusal_is_printed_as_data_with_json(tmp_path):
    """A refusal with --json: exit 2, the error line on stderr, the refusal (category, numbers) on stdout."""
    narrow = tmp_path / "narrow_belt.yaml"
    narrow.write_text((ROOT / "config/cell_sensor_based.yaml").read_text().replace("x_max: 0.35", "x_max: 0.025"))
    r = run(str(ROOT / "config/parts/rectangle.yaml"), "--start", "0.1", "0.0", "0.0", "--cell", str(narrow),
            "--json")
    assert r.returncode == 2 and "no stable push is possible" in r.stderr
    out = json.loads(r.stdout)
    assert out["refused"] and out["category"] == "cell_too_small" and out["geometric"]
    assert out["quantities"]["belt_width"] == pytest.approx(0.025)
