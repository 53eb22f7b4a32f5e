"""Real-time factor of ``diagrams/stand_double.yaml`` on every terrain,
with point contact (four corner spheres a sole) and with the hydroelastic
sole pads, all measured in one run of this script (the figures in
docs/terrain.md come from it).

Each row is one simulation of ``--duration`` seconds of THOR standing in
double support at the origin of the terrain; the table also says whether
it stood (``fell``) and the largest stance-sole tilt.

Usage: python examples/terrain_speed.py [--duration 4] [--json]
       [--terrains Cement Grass ...]
"""

import argparse
import json
import sys
from pathlib import Path

from thor_drake.errors import ThorInputError
from thor_drake.run import run
from thor_drake.scenario import load_scenario

SCENARIO = (Path(__file__).resolve().parents[1] / "diagrams"
            / "stand_double.yaml")
#: Terrain (YAML of the `terrain` key) per row label.
TERRAINS = {
    "Cement": "!Cement {}",
    "Grass": "!Grass {}",
    "Gravel": "!Gravel {}",
    "CinderBlocks": "!CinderBlocks {}",
    "Steps": "!Steps {}",
    "BalanceBoard": "!BalanceBoard {hinge_stiffness: 2000.0}",
    "Slope": "!Slope {angle_deg: 5.0, friction: 0.8}",
}
CONTACT_MODELS = ("point", "hydroelastic_with_fallback")


def measure(terrains=tuple(TERRAINS), duration=4.0):
    """[{terrain, contact_model, real_time_factor, fell, ...}] rows."""
    rows = []
    for name in terrains:
        for model in CONTACT_MODELS:
            s = load_scenario(SCENARIO, overrides=[
                f"terrain={TERRAINS[name]}", f"plant.contact_model={model}"])
            m = run(scenario=s, duration=duration).metrics
            rows.append({
                "terrain": name, "contact_model": model,
                "real_time_factor": m["real_time_factor"],
                "wall_time_s": m["wall_time_s"], "fell": m["fell"],
                "stance_sole_tilt_max_rad": m["stance_sole_tilt_max_rad"]})
    return rows


def table(rows) -> str:
    by = {}
    for r in rows:
        by.setdefault(r["terrain"], {})[r["contact_model"]] = r
    lines = ["| terrain | point RTF | hydroelastic RTF | hydro / point | "
             "stood (point, hydro) |", "|---|---|---|---|---|"]
    for name, d in by.items():
        p, h = d["point"], d["hydroelastic_with_fallback"]
        lines.append(
            f"| {name} | {p['real_time_factor']:.2f} | "
            f"{h['real_time_factor']:.2f} | "
            f"{h['real_time_factor'] / p['real_time_factor']:.2f} | "
            f"{'no' if p['fell'] else 'yes'}, "
            f"{'no' if h['fell'] else 'yes'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--terrains", nargs="+", default=list(TERRAINS),
                    choices=list(TERRAINS))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        rows = measure(a.terrains, a.duration)
    except ThorInputError as e:
        print(f"terrain_speed: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(rows, indent=2) if a.json else table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
