"""Reads a C3D file with two independent readers (ezc3d and py-c3d) for the writer tests.

Usage: c3d_readers.py FILE OUTDIR
Writes OUTDIR/<reader>.f32 (frames x points x 3 little-endian float32, NaN for gaps) and prints a
JSON summary per reader: frames, points, labels, rate, units.
"""
import json
import sys
import warnings

import numpy as np


def with_ezc3d(path):
    import ezc3d

    c = ezc3d.c3d(path)
    pts = c["data"]["points"]  # 4 x points x frames, NaN for gaps
    xyz = np.transpose(pts[:3], (2, 1, 0)).astype(np.float32)
    p = c["parameters"]["POINT"]
    return xyz, {
        "labels": list(p["LABELS"]["value"]),
        "rate": float(c["header"]["points"]["frame_rate"]),
        "units": p["UNITS"]["value"][0],
    }


def with_pyc3d(path):
    import c3d

    frames = []
    with open(path, "rb") as f, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = c3d.Reader(f)
        for _, points, _ in r.read_frames():
            xyz = points[:, :3].astype(np.float32).copy()
            xyz[points[:, 3] < 0] = np.nan
            frames.append(xyz)
        meta = {
            "labels": [l.strip() for l in r.point_labels],
            "rate": float(r.point_rate),
            "units": r.get("POINT:UNITS").string_value.strip(),
        }
    return np.array(frames, dtype=np.float32).reshape(len(frames), -1, 3), meta


def main():
    path, out = sys.argv[1], sys.argv[2]
    summary = {}
    for name, read in [("ezc3d", with_ezc3d), ("pyc3d", with_pyc3d)]:
        xyz, meta = read(path)
        xyz.astype("<f4").tofile(f"{out}/{name}.f32")
        meta["frames"], meta["points"] = int(xyz.shape[0]), int(xyz.shape[1])
        summary[name] = meta
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
