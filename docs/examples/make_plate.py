"""Writes docs/examples/plate.dxf, the drawing of the README's walkthrough (ezdxf): a 60 x 40 mm plate with
one rounded corner (a polyline bulge), a chamfer and a 10 mm hole, in millimetres."""
import math
from pathlib import Path

import ezdxf

doc = ezdxf.new("R2010")
doc.header["$INSUNITS"] = 4   # mm
msp = doc.modelspace()
b = math.tan(math.radians(90) / 4)   # a quarter circle
msp.add_lwpolyline([(0, 0, 0), (60, 0, 0), (60, 25, b), (45, 40, 0), (8, 40, 0), (0, 32, 0)], format="xyb",
                   close=True, dxfattribs={"layer": "OUTLINE"})
msp.add_circle((18, 16), 5, dxfattribs={"layer": "OUTLINE"})
msp.add_text("PLATE-01", dxfattribs={"layer": "TEXT", "height": 3}).set_placement((5, -8))
doc.saveas(Path(__file__).with_name("plate.dxf"))
