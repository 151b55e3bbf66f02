"""Part identification on the plant's camera renders: identification rate of the recipe's parts, rejection of
seeded random parts not in the recipe, mirror images, random recipes of three random parts (docs/recipes.md).

    ./run python bench/bench_identify.py [--n 100]      # writes bench/results/identify.json
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))
from test_vision_identify import (RECIPE, RECIPE_ID, UNKNOWN, free_polygon, identifier, mirrored,  # noqa: E402
                                  part_from_dict, random_parts, render, resting_polygon)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=100, help="renders per case")
    n = p.parse_args().n
    rng = np.random.default_rng(0)
    out = {}
    t0 = time.perf_counter()
    for rp in RECIPE.parts:
        res = [RECIPE_ID.identify(render(resting_polygon(rp.part, rng) if k % 4 else free_polygon(rp.part, rng)))
               for k in range(n)]
        own = [next(s for s in r.scores if s.name == rp.name).deviation_px for r in res]
        out[rp.name] = {"n": n, "correct": sum(r.name == rp.name for r in res),
                        "wrong": sum(r.name not in (rp.name, UNKNOWN) for r in res),
                        "deviation_px_max": float(np.max(own)), "deviation_px_mean": float(np.mean(own)),
                        "confidence_min": float(min(r.confidence for r in res))}
        m = [RECIPE_ID.identify(render(resting_polygon(mirrored(rp.part), rng))) for _ in range(n // 4)]
        out[rp.name + "_mirrored"] = {"n": len(m), "rejected": sum(r.unknown for r in m),
                                      "own_deviation_px_min": float(min(next(s for s in r.scores if s.name == rp.name)
                                                                        .deviation_px for r in m))}
    seen = rejected = 0
    closest = []
    for d in random_parts(1000, 5 * n):
        r = RECIPE_ID.identify(render(resting_polygon(part_from_dict(d), rng)))
        if r.rejection is None:
            seen += 1
            rejected += r.unknown
            closest.append(min(s.deviation_px for s in r.scores))
    out["random_not_in_recipe"] = {"n": seen, "rejected": rejected, "closest_deviation_px": float(min(closest))}
    tot = cor = wrong = amb = 0
    own_max = 0.0
    for trial in range(n // 2):
        parts = [part_from_dict(d) for d in random_parts(5000 + trial, 3)]
        ident = identifier(parts, ["a", "b", "c"])
        for part, name in zip(parts, "abc"):
            r = ident.identify(render(resting_polygon(part, rng)))
            if r.rejection is not None:
                continue
            tot += 1
            cor += r.name == name
            wrong += r.name not in (name, UNKNOWN)
            amb += r.reason.startswith("ambiguous")
            own_max = max(own_max, next(s for s in r.scores if s.name == name).deviation_px)
    out["random_recipes"] = {"n": tot, "correct": cor, "wrong": wrong, "ambiguous": amb,
                             "own_deviation_px_max": own_max}
    out["wall_s"] = time.perf_counter() - t0
    print(f"{'case':28} {'n':>5} {'result':>30}")
    for k, v in out.items():
        if isinstance(v, dict):
            print(f"{k:28} {v['n']:5d} {json.dumps({a: b for a, b in v.items() if a != 'n'})}")
    Path(__file__).resolve().parent.joinpath("results", "identify.json").write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
