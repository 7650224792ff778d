"""Compares what ezc3d reads from a C3D file and from our rewrite of it.

Usage: c3d_carry.py INPUT OUTPUT [--no-points] [--scale F]
Prints a JSON object: "mismatches" (everything that differs but for the parameters our point
writer sets itself, and the points with --no-points), and counts of what was compared. With
--scale F the output's points and force plate corners and origins are the input's times F (a
conversion of units).

       c3d_carry.py --add-analog INPUT OUTPUT
Writes INPUT with three analog channels (4 samples per frame) and a SUBJECTS group added, as a
capture with analog data for tests.
"""
import json
import sys

import ezc3d
import numpy as np

# Set by the point writer; everything else must come through unchanged.
OWNED = {
    "POINT": {"USED", "SCALE", "RATE", "DATA_START", "FRAMES", "LONG_FRAMES", "UNITS"},
    "TRIAL": {"ACTUAL_START_FIELD", "ACTUAL_END_FIELD"},
}


def owned(group, name):
    if group == "POINT" and name.startswith("LABELS") and (name == "LABELS" or name[6:].isdigit()):
        return True
    return name in OWNED.get(group, set())


def same(x, y):
    x, y = np.asarray(x), np.asarray(y)
    if x.dtype.kind in "US" or y.dtype.kind in "US":
        return [str(v).strip() for v in x.ravel()] == [str(v).strip() for v in y.ravel()]
    if x.shape != y.shape:
        return False
    return bool(np.allclose(x, y, rtol=1e-6, atol=1e-9, equal_nan=True))


def add_analog(src, out):
    c = ezc3d.c3d(src)
    frames = c["data"]["points"].shape[2]
    rate = c["parameters"]["POINT"]["RATE"]["value"][0]
    per = 4
    c["parameters"]["ANALOG"]["USED"]["value"] = [3]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [rate * per]
    c.add_parameter("ANALOG", "LABELS", ["EMG1", "EMG2", "FORCE"])
    c.add_parameter("ANALOG", "SCALE", [0.5, 0.25, 2.0])
    c.add_parameter("ANALOG", "OFFSET", [0, 0, 0])
    c.add_parameter("ANALOG", "UNITS", ["V", "V", "N"])
    c.add_parameter("SUBJECTS", "NAMES", ["Actor"])
    t = np.arange(frames * per)
    c["data"]["analogs"] = np.stack([np.sin(t * 0.01), np.cos(t * 0.02), t * 0.001])[None].astype(float)
    c.write(out)


def compare_points(pa, pb, mismatches):
    # Our reader takes a sample at exactly (0, 0, 0) for a gap, as most vendors mean it.
    if pa.shape != pb.shape:
        mismatches.append(f"points {pa.shape} became {pb.shape}")
        return
    gap = np.isnan(pa).any(axis=0) | (pa == 0).all(axis=0)
    if not (np.isnan(pb).all(axis=0) == gap).all():
        mismatches.append("gaps moved")
    elif not np.allclose(pa[:, ~gap], pb[:, ~gap], rtol=1e-6, atol=1e-4):
        mismatches.append("points differ")


# Lengths in the points' unit, scaled with them.
LENGTHS = {("FORCE_PLATFORM", "CORNERS"), ("FORCE_PLATFORM", "ORIGIN")}


def main(src, out, points=True, scale=1.0):
    a, b = ezc3d.c3d(src), ezc3d.c3d(out)
    mismatches = []
    params = 0
    for group in a["parameters"]:
        if group.startswith("__"):
            continue
        ga = a["parameters"][group]
        gb = b["parameters"].get(group)
        if gb is None:
            mismatches.append(f"group {group} is missing")
            continue
        for name, pa in ga.items():
            if name.startswith("__") or owned(group, name):
                continue
            params += 1
            pb = gb.get(name)
            va = pa["value"]
            if (group, name) in LENGTHS:
                va = np.asarray(va) * scale
            if pb is None:
                mismatches.append(f"{group}:{name} is missing")
            elif not same(va, pb["value"]):
                mismatches.append(f"{group}:{name} {pa['value']!r} became {pb['value']!r}")
            elif pa["description"].strip() != pb["description"].strip():
                mismatches.append(f"{group}:{name} description changed")
    aa, ab = a["data"]["analogs"], b["data"]["analogs"]
    if aa.shape != ab.shape:
        mismatches.append(f"analogs {aa.shape} became {ab.shape}")
    elif not np.allclose(aa, ab, rtol=1e-6, atol=1e-6, equal_nan=True):
        mismatches.append(f"analogs differ by up to {np.nanmax(np.abs(aa - ab))}")
    ea, eb = a["header"]["events"], b["header"]["events"]
    if ea["size"] != eb["size"] or list(ea["events_label"]) != list(eb["events_label"]):
        mismatches.append("header events differ")
    elif not np.allclose(ea["events_time"], eb["events_time"], rtol=1e-6):
        mismatches.append("header event times differ")
    if points:
        compare_points(a["data"]["points"][:3] * scale, b["data"]["points"][:3], mismatches)
    print(json.dumps({"mismatches": mismatches, "parameters": params, "analog_samples": int(aa.size),
                      "events": int(ea["size"])}))


if __name__ == "__main__":
    if sys.argv[1] == "--add-analog":
        add_analog(sys.argv[2], sys.argv[3])
    else:
        rest = sys.argv[3:]
        scale = float(rest[rest.index("--scale") + 1]) if "--scale" in rest else 1.0
        main(sys.argv[1], sys.argv[2], points="--no-points" not in rest, scale=scale)
