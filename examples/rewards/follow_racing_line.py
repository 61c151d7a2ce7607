"""Follow the racing line: reward being close to the track's racing line and driving the
speed its profile has there.

The line comes from `racer line`, which writes it as `line.csv` (columns x, y, distance,
offset, curvature, speed) for a built-in track or a waypoint file:

    racer line reInvent2019_wide --out rewards/
    export RACING_LINE_CSV=$PWD/rewards/line.csv

and train with `reward_function = "rewards/follow_racing_line.py"` on the same track (for a
reversed track, `racer line TRACK --reverse`). The file is found as RACING_LINE_CSV names
it, else as LINE_CSV below says: an absolute path, or a name looked up beside this file and
then in the working directory. `racer train` runs a copy of this file kept in the stage
directory (`reward_function.py`), so a line.csv left beside the original is not beside the
copy: name it in RACING_LINE_CSV, give LINE_CSV an absolute path, or put it in the stage
directory.

The CSV is read once, when the file is loaded. Each step the reward is
  closeness^2 + 0.5 * closeness * speed_match   (plus 1e-3; 1e-3 off the track)
where closeness = 1 - distance to the nearest line point / half the track width (at least 0)
and speed_match = 1 - |speed - the line's speed there| / the line's speed (at least 0).
"""
import csv
import math
import os


# Where the racing line is when RACING_LINE_CSV is not set (see the docstring).
LINE_CSV = "line.csv"


def _find_line():
    if os.environ.get("RACING_LINE_CSV"):
        return os.environ["RACING_LINE_CSV"]
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), LINE_CSV)
    for path in (here, os.path.abspath(LINE_CSV)):
        if os.path.isfile(path):
            return path
    return here


def _load_line():
    path = _find_line()
    if not os.path.isfile(path):
        raise FileNotFoundError(
            f"{path}: no racing line; write one with `racer line TRACK --out DIR` and name "
            "DIR/line.csv in RACING_LINE_CSV (or in LINE_CSV of this file)"
        )
    with open(path, newline="") as f:
        rows = [(float(r["x"]), float(r["y"]), float(r["speed"])) for r in csv.DictReader(f)]
    if len(rows) < 3:
        raise ValueError(f"{path}: {len(rows)} rows; a racing line has hundreds")
    return rows


LINE = _load_line()


def reward_function(params):
    if params["is_offtrack"] or not params["all_wheels_on_track"]:
        return 1e-3
    x, y = params["x"], params["y"]

    # The nearest point of the line (a few hundred points: a plain scan is quick enough).
    best, nearest = math.inf, LINE[0]
    for p in LINE:
        d = (p[0] - x) ** 2 + (p[1] - y) ** 2
        if d < best:
            best, nearest = d, p
    distance = math.sqrt(best)

    closeness = max(0.0, 1.0 - distance / (0.5 * params["track_width"]))
    target = nearest[2]
    speed_match = max(0.0, 1.0 - abs(params["speed"] - target) / max(target, 1e-6))
    return float(1e-3 + closeness**2 + 0.5 * closeness * speed_match)
