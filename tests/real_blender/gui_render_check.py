"""Run inside a real Blender with a window (under Xvfb): F12 on the open file.

``blender --factory-startup --addons MODULE shot.blend --python gui_render_check.py -- OUT.json``

Once the window is up, a timer presses F12's operator as the UI runs it (a render job
on its own thread, ``write_still`` so the render's EXR is written), waits for the
render to end and its image to be written, records the scenes the file holds then,
and quits. The test outside
compares the render's EXR with the layers GI Layers wrote for it.
"""

import json
import sys
import traceback
from pathlib import Path

import bpy

OUT = Path(sys.argv[sys.argv.index("--") + 1])
result = {"ended": []}
state = {"waits": 0}


@bpy.app.handlers.persistent
def ended(scene, _depsgraph=None):
    result["ended"].append(scene.name)


bpy.app.handlers.render_complete.append(ended)
bpy.app.handlers.render_cancel.append(ended)


def finish():
    OUT.write_text(json.dumps(result, indent=2))
    bpy.ops.wm.quit_blender()


def step():
    try:
        window = bpy.context.window_manager.windows[0]
        if "invoke" not in result:
            with bpy.context.temp_override(window=window, screen=window.screen, area=window.screen.areas[0]):
                result["invoke"] = sorted(bpy.ops.render.render("INVOKE_DEFAULT", write_still=True))
            return 0.5
        scene = bpy.context.scene
        # F12 writes a still without a frame number ("//render/f_.exr").
        written = sorted(Path(bpy.path.abspath(scene.render.filepath)).parent.glob("*.exr"))
        if not (scene.name in result["ended"] and written) and state["waits"] < 240:
            state["waits"] += 1
            return 0.5
        result["image"] = str(written[0]) if written else None
        result["scenes_after"] = sorted(s.name for s in bpy.data.scenes)
        finish()
    except Exception:
        result["error"] = traceback.format_exc()
        finish()
    return None


bpy.app.timers.register(step, first_interval=2.0)
