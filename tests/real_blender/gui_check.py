"""Run inside a real Blender with a window (under Xvfb): check the panel and the node.

``blender --factory-startup --addons MODULE shot.blend --python gui_check.py -- OUT_DIR``

Steps run from a timer once the window is up: turn the largest area into View Layer
Properties and record, through a layout that forwards to the real one, every widget
the GI Layers panel draws when Blender redraws it; screenshot that area; turn it into
the compositor's node editor and screenshot it; write ``gui.json`` (what was found,
or the error) and quit. The test outside reads the JSON and the PNGs.
"""

import json
import sys
import traceback
from pathlib import Path

import bpy

OUT = Path(sys.argv[sys.argv.index("--") + 1])
OUT.mkdir(parents=True, exist_ok=True)
result = {"drawn": [], "operators": [], "screenshots": [], "steps": []}


class RecordingLayout:
    """Forwards every call to Blender's UILayout and records the widgets made."""

    def __init__(self, real):
        object.__setattr__(self, "_real", real)

    def __getattr__(self, name):
        attr = getattr(self._real, name)
        if name == "prop":
            def prop(data, identifier, **kwargs):
                result["drawn"].append(identifier)
                return attr(data, identifier, **kwargs)
            return prop
        if name == "operator":
            def operator(idname, **kwargs):
                result["operators"].append(idname)
                return attr(idname, **kwargs)
            return operator
        if name in ("row", "column", "box", "split", "column_flow", "grid_flow"):
            return lambda *a, **k: RecordingLayout(attr(*a, **k))
        return attr

    def __setattr__(self, name, value):
        setattr(self._real, name, value)


def panel_class():
    return next(cls for cls in bpy.types.Panel.__subclasses__() if cls.__name__ == "VIEWLAYER_PT_gi_layers")


def largest_area(window):
    return max(window.screen.areas, key=lambda a: a.width * a.height)


def read_xwd(data: bytes):
    """An XWD dump (``xwd -root``, 24/32-bit TrueColor ZPixmap) as (H, W, 3) floats 0..1.

    Blender's own screenshot operators read the GL front buffer, which is black under
    Xvfb with Mesa; the X server's copy of the screen is what was drawn.
    """
    import numpy as np

    header = np.frombuffer(data[:100], dtype=">u4")
    header_size, width, height = int(header[0]), int(header[4]), int(header[5])
    byte_order, bits_per_pixel, bytes_per_line = int(header[7]), int(header[11]), int(header[12])
    ncolors = int(header[19])
    red_mask, green_mask, blue_mask = (int(m) for m in header[14:17])
    if bits_per_pixel != 32:
        raise RuntimeError(f"xwd: {bits_per_pixel} bits per pixel, expected 32")
    offset = header_size + 12 * ncolors
    rows = np.frombuffer(data[offset:offset + bytes_per_line * height], dtype="<u4" if byte_order == 0 else ">u4")
    pixels = rows.reshape(height, bytes_per_line // 4)[:, :width]
    channels = []
    for mask in (red_mask, green_mask, blue_mask):
        shift = (mask & -mask).bit_length() - 1
        channels.append(((pixels & mask) >> shift) / (mask >> shift))
    return np.stack(channels, axis=-1)


def save_png(rgb, path):
    """Through Blender's own image writer (no other imaging module is needed)."""
    import numpy as np

    h, w = rgb.shape[:2]
    image = bpy.data.images.new(path.stem, w, h)
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = rgb[::-1]  # Blender's pixels start at the bottom row
    image.pixels.foreach_set(rgba.ravel())
    image.filepath_raw, image.file_format = str(path), "PNG"
    image.save()
    bpy.data.images.remove(image)


def screenshot(window, area, name):
    """The X screen's pixels of ``area`` (the whole window when ``area`` is None)."""
    import subprocess

    dump = subprocess.run(["xwd", "-root", "-silent"], capture_output=True, check=True).stdout
    screen = read_xwd(dump)
    top = screen.shape[0] - (window.y + window.height)  # Blender counts y from the bottom
    if area is not None:
        top += window.height - (area.y + area.height)
        screen = screen[top:top + area.height, window.x + area.x:window.x + area.x + area.width]
    else:
        screen = screen[top:top + window.height, window.x:window.x + window.width]
    path = OUT / name
    save_png(screen, path)
    result["screenshots"].append({"file": str(path), "mean": float(screen.mean()), "std": float(screen.std())})


state = {"step": 0}


def step():
    try:
        window = bpy.context.window_manager.windows[0]
        area = largest_area(window)
        n = state["step"]
        state["step"] += 1
        result["steps"].append(n)
        if n == 0:
            # The first-run splash (no saved preferences) covers the window: Esc closes it.
            import subprocess

            subprocess.run(["xdotool", "key", "Escape"], check=True)
            cls = panel_class()
            result["panel"] = {"registered": cls.is_registered, "space": cls.bl_space_type, "context": cls.bl_context}
            original = cls.draw

            class Recording:
                def __init__(self, panel):
                    self.layout = RecordingLayout(panel.layout)

            cls.draw = lambda self, context: original(Recording(self), context)
            area.type = "PROPERTIES"
            area.spaces.active.context = "VIEW_LAYER"
            area.tag_redraw()
            return 1.0
        if n == 1:
            # GI Layers is the tab's last panel: scroll the editor to the bottom, as a user would.
            import subprocess

            x = window.x + area.x + area.width // 2
            y = window.height - (area.y + area.height // 2)
            subprocess.run(["xdotool", "mousemove", str(x), str(y), "click", "--repeat", "60", "--delay", "5", "5",
                            "mousemove", "0", "0"], check=True)  # off the panel: no tooltip over it
            return 1.0
        if n == 2:
            result["properties_context"] = area.spaces.active.context
            screenshot(window, area, "panel.png")
            # The panel's button as the UI runs it: modal, one frame per timer tick.
            with bpy.context.temp_override(window=window, screen=window.screen, area=area):
                result["render_invoke"] = sorted(bpy.ops.gi_layers.render(
                    "INVOKE_DEFAULT", frame_start=1, frame_end=2, directory=str(OUT / "modal")))
            area.type = "NODE_EDITOR"
            space = area.spaces.active
            space.tree_type = "CompositorNodeTree"
            scene = bpy.context.scene
            tree = scene.compositing_node_group if hasattr(scene, "compositing_node_group") else scene.node_tree
            if "node_tree" in space.bl_rna.properties and not space.node_tree:
                space.node_tree = tree
            result["nodes"] = {n.name: {"type": n.bl_idname, "outputs": [s.name for s in n.outputs if s.enabled],
                                        "tree": n.node_tree.name if getattr(n, "node_tree", None) else None}
                               for n in tree.nodes}
            area.tag_redraw()
            return 1.0
        if n == 3:
            region = next(r for r in area.regions if r.type == "WINDOW")
            with bpy.context.temp_override(window=window, screen=window.screen, area=area, region=region):
                bpy.ops.node.view_all()
            return 1.0
        if n == 4:
            result["modal_files"] = sorted(p.name for p in (OUT / "modal").glob("*"))
            if len(result["modal_files"]) < 4 and state.setdefault("waits", 0) < 30:
                state["waits"] += 1  # the modal run renders a frame per timer tick
                state["step"] = 4
                return 0.5
            screenshot(window, area, "compositor.png")
            screenshot(window, None, "window.png")
            finish(0)
            return None
    except Exception:
        result["error"] = traceback.format_exc()
        finish(1)
        return None


def finish(code):
    (OUT / "gui.json").write_text(json.dumps(result, indent=2))
    bpy.ops.wm.quit_blender()


bpy.app.timers.register(step, first_interval=2.0)
