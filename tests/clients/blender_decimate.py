# Blender's own key reduction, for comparison with orthoblend's: import an asset with a key per
# frame, run the Graph Editor's Decimate (mode "Error") on each shape key's f-curve with its own
# error margin, and evaluate the decimated curves at every captured frame as Blender plays them.
#
# blender -b --factory-startup --python blender_decimate.py -- IN.glb MARGINS.json
#   MARGINS.json: {"rate": capture Hz, "frames": N, "trials": [{"shape": margin, ...}, ...]},
#   margins in the asset's stored weight units.
# Prints one line "orthoblend-decimate {json}": per trial, per shape key, the keys Decimate kept,
# the frames of those keys, and the curve's value at each captured frame.
import json
import sys

import bpy
import numpy

# Blender 3.4's glTF importer uses numpy.bool, which numpy 1.24 removed.
if not hasattr(numpy, "bool"):
    numpy.bool = bool

argv = sys.argv[sys.argv.index("--") + 1:]
src, margins_path = argv[0], argv[1]
with open(margins_path) as f:
    spec = json.load(f)

bpy.ops.import_scene.gltf(filepath=src)
scene = bpy.context.scene
fps = scene.render.fps / scene.render.fps_base
face = next(o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys and o.name == "face")
for o in bpy.data.objects:
    o.select_set(o == face)
bpy.context.view_layer.objects.active = face
action = face.data.shape_keys.animation_data.action

# The Graph Editor acts on the selected keys of the selected curves; background Blender has a
# window, so one of its areas becomes a Graph Editor.
window = bpy.context.window
area = window.screen.areas[0]
area.type = "GRAPH_EDITOR"
region = next(r for r in area.regions if r.type == "WINDOW")

curves = {}
for fc in action.fcurves:
    name = fc.data_path[len('key_blocks["'):-len('"].value')]
    co = [0.0] * (2 * len(fc.keyframe_points))
    fc.keyframe_points.foreach_get("co", co)
    curves[name] = (fc, co, fc.keyframe_points[0].interpolation)

frames = [f / spec["rate"] * fps for f in range(spec["frames"])]
trials = []
for margins in spec["trials"]:
    result = {}
    for name, margin in margins.items():
        fc, co, interpolation = curves[name]
        # Back to the imported keys before each trial.
        fc.keyframe_points.clear()
        fc.keyframe_points.add(len(co) // 2)
        fc.keyframe_points.foreach_set("co", co)
        for k in fc.keyframe_points:
            k.interpolation = interpolation
        fc.update()
        for other in action.fcurves:
            other.select = other == fc
        for k in fc.keyframe_points:
            k.select_control_point = True
        with bpy.context.temp_override(window=window, screen=window.screen, area=area, region=region):
            bpy.ops.graph.decimate(mode="ERROR", remove_error_margin=margin)
        result[name] = {
            "keys": len(fc.keyframe_points),
            "frames": [k.co[0] / fps * spec["rate"] for k in fc.keyframe_points],
            "values": [fc.evaluate(t) for t in frames],
        }
    trials.append(result)
print("orthoblend-decimate " + json.dumps({"fps": fps, "trials": trials}))
