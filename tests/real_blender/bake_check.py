"""Run inside a real Blender (``blender -b --python bake_check.py -- MODULE OUT.npz``):
the installed extension's UV bake and Cycles' own AO bake of the same object, for
``test_real_blender.py`` to compare texel by texel.

The scene is the bake scenes' ``occluders`` (a cube among others on a ground plane),
built by the repository's development package (``gilayers_dev.bake_scenes``, not in
the zip); both bakes run at 64x64 with 64 samples and no margin, ours with this
Blender's raster rules (``RASTER_RULES``, chosen by its version).
"""

import importlib
import sys
from pathlib import Path

import bpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository, for gilayers_dev
from gilayers_dev import bake_scenes  # noqa: E402

module, out = sys.argv[sys.argv.index("--") + 1:][:2]
bake = importlib.import_module(f"{module}.blender.bake")

_, name = bake_scenes.occluders()
result, image = bake.bake_uv([name], (64, 64), 64, margin=0, seed=1)
ours_pixels = np.empty(64 * 64 * 4, np.float32)
image.pixels.foreach_get(ours_pixels)
_, name = bake_scenes.occluders()
theirs, mask, _ = bake.cycles_bake(name, (64, 64), 64, 0, seed=2)
np.savez(out, ours=result.ao, kind=result.kind, image=ours_pixels.reshape(64, 64, 4), theirs=theirs, mask=mask,
         version=np.array(bpy.app.version))
print("GI Layers: bake check written")
