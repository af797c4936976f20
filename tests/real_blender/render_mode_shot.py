"""Run inside a real Blender (``blender -b --python render_mode_shot.py -- MODULE OUT.blend``):
the shot of ``tests/render_mode_scene.py`` (rendered geometry unlike the viewport's),
GI Layers' depth enabled on its view layer, Cycles set up for a Depth pass of point
samples at pixel centres (``reference.configure_cycles``) written as a multilayer EXR,
so ``blender -b OUT.blend -f 1`` writes both depths of one render side by side.
"""

import importlib
import sys
from pathlib import Path

import bpy

module, out = sys.argv[sys.argv.index("--") + 1:][:2]
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for render_mode_scene
import render_mode_scene  # noqa: E402

reference = importlib.import_module(f"{module}.blender.reference")
scene = render_mode_scene.build()
view_layer = scene.view_layers[0]
settings = view_layer.gi_layers
settings.enabled, settings.use_ao, settings.layer_depth = True, False, True
settings.output_directory = "//gilayers/"
reference.configure_cycles(scene, view_layer, samples=1, ao_distance=None)
scene.render.filepath = "//render/f_"
bpy.ops.wm.save_as_mainfile(filepath=out)
print("made", out)
