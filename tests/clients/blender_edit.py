# The animator's round trip, scripted: import an orthoblend asset into Blender, offset one shape
# key's keyframes over a time range, export it again.
#
# blender -b --factory-startup --python blender_edit.py -- IN.glb OUT.glb SAMPLING [SHAPE T0 T1 DELTA]
#   SAMPLING: "sampled" (Blender's default, every scene frame baked) or "keys" (keys kept).
#   SHAPE T0 T1 DELTA: add DELTA to SHAPE's keys between T0 and T1 seconds; CLIP:SHAPE only in
#   the clip CLIP's actions (an asset of many takes has one action per clip and object).
# Prints one line "orthoblend-blender {json}" with what Blender did to the weights: per shape key
# its slider range and how many keyed values lie outside it (Blender clamps those in the
# viewport and the sliders), the value Blender evaluates where the curve leaves the range, every
# action, and per object the NLA tracks the importer put the clips on.
import json
import sys

import bpy
import numpy

# Blender 3.4's glTF importer uses numpy.bool, which numpy 1.24 removed.
if not hasattr(numpy, "bool"):
    numpy.bool = bool

argv = sys.argv[sys.argv.index("--") + 1:]
src, dst, sampling = argv[0], argv[1], argv[2]
edit = argv[3:7] if len(argv) >= 7 else None

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=src)
scene = bpy.context.scene
fps = scene.render.fps / scene.render.fps_base

face = next(o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys and o.name == "face")
keys = face.data.shape_keys
action = keys.animation_data.action
report = {"fps": fps, "shapes": {}, "clamped_example": None}
report["actions"] = sorted(a.name for a in bpy.data.actions)
report["tracks"] = {
    o.name: sorted(t.name for t in ad.nla_tracks)
    for o in bpy.data.objects
    for ad in [o.data.shape_keys.animation_data if o.type == "MESH" and o.data.shape_keys else o.animation_data]
    if ad
}
for kb in keys.key_blocks[1:]:
    fc = action.fcurves.find(f'key_blocks["{kb.name}"].value')
    values = [k.co[1] for k in fc.keyframe_points] if fc else []
    outside = [(k.co[0], k.co[1]) for k in fc.keyframe_points if not kb.slider_min - 1e-6 <= k.co[1] <= kb.slider_max + 1e-6] if fc else []
    report["shapes"][kb.name] = {
        "slider": [kb.slider_min, kb.slider_max],
        "min": min(values, default=0.0),
        "max": max(values, default=0.0),
        "outside": len(outside),
    }
    if outside and report["clamped_example"] is None:
        frame, value = outside[0]
        scene.frame_set(int(frame), subframe=frame - int(frame))
        report["clamped_example"] = {
            "shape": kb.name,
            "frame": frame,
            "curve": fc.evaluate(frame),
            "slider_value": kb.value,
        }

if edit:
    name, t0, t1, delta = edit[0], float(edit[1]), float(edit[2]), float(edit[3])
    clip, _, name = name.rpartition(":")
    for act in bpy.data.actions:
        if clip and not act.name.startswith(clip + "_"):
            continue
        fc = act.fcurves.find(f'key_blocks["{name}"].value')
        if fc is None:
            continue
        for kp in fc.keyframe_points:
            if t0 * fps - 1e-3 <= kp.co[0] <= t1 * fps + 1e-3:
                kp.co[1] += delta
                kp.handle_left[1] += delta
                kp.handle_right[1] += delta
        fc.update()
    report["edited"] = {"clip": clip, "shape": name, "t0": t0, "t1": t1, "delta": delta}

bpy.ops.export_scene.gltf(
    filepath=dst,
    export_format="GLB",
    export_animations=True,
    export_morph=True,
    export_morph_normal=True,
    export_force_sampling=(sampling == "sampled"),
)
print("orthoblend-blender " + json.dumps(report))
