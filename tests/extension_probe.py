"""Install the extension zip into a fresh Blender and record what enabling it changes.

Run by tests/test_extension.py as ``python tests/extension_probe.py ZIP REPO_DIR OUT.json``
in its own process, with ``BLENDER_USER_RESOURCES`` pointing at a temporary folder: a
clean user configuration, and none of the classes the rest of the test suite
registers from the repository's ``gi_layers`` package. The probe installs the zip with
``bpy.ops.extensions.package_install_files`` into a user repository at REPO_DIR, then
enables, uses (extraction and a depth render, which registers a render engine and
makes a GL context), disables, and does all that a second time. It records Blender's
state before and after each step as differences from the state before installation;
the test asserts on them (so a failure names what leaked).

Timers cannot be listed through bpy, so ``bpy.app.timers.register`` is wrapped before
anything is installed and every function handed to it is asked ``is_registered``.
"""

import gc
import importlib
import json
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

import bpy
import addon_utils

REPO = "gi_layers_test"
MODULE = f"bl_ext.{REPO}.gi_layers"

_timer_functions = []
_register_timer = bpy.app.timers.register


def _recording_register(function, *args, **kwargs):
    _timer_functions.append(function)
    return _register_timer(function, *args, **kwargs)


bpy.app.timers.register = _recording_register


def _name(obj) -> str:
    return f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', repr(obj))}"


def _python_classes(root) -> set:
    """Every Python-defined, registered subclass of ``root`` (bpy_struct), recursively."""
    found, stack = set(), list(root.__subclasses__())
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        if getattr(cls, "is_registered", False) and not cls.__module__.startswith("bpy.types"):
            found.add(cls)
    return found


def snapshot() -> dict:
    """Blender's state that an add-on can add to, as sets of hashable items.

    Not ``bpy.app.driver_namespace``: merely reading it makes bpy 4.5 (as a module) hang
    at exit.
    """
    state = {
        "bpy.types names": set(dir(bpy.types)),
        "registered classes": {(_name(c), id(c)) for c in _python_classes(bpy.types.bpy_struct)},
        "render engines": {item.identifier for item in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items},
        "timers": {(_name(f), id(f)) for f in _timer_functions if bpy.app.timers.is_registered(f)},
        "RNA properties": set(),
        "app handlers": set(),
        "addon keymap items": set(),
    }
    for name in dir(bpy.types):
        rna = getattr(getattr(bpy.types, name, None), "bl_rna", None)
        if rna is not None:
            state["RNA properties"].update(f"{name}.{key}" for key in rna.properties.keys())
    for name in dir(bpy.app.handlers):
        handlers = getattr(bpy.app.handlers, name)
        if isinstance(handlers, list):
            state["app handlers"].update((name, _name(f), id(f)) for f in handlers)
    keyconfig = bpy.context.window_manager.keyconfigs.addon
    if keyconfig is not None:
        for keymap in keyconfig.keymaps:
            state["addon keymap items"].update((keymap.name, item.idname, item.id) for item in keymap.keymap_items)
    return state


def difference(before: dict, after: dict) -> dict:
    """``{category: {"added": [...], "removed": [...]}}`` for categories that changed."""
    changed = {}
    for key in before:
        added, removed = after[key] - before[key], before[key] - after[key]
        if added or removed:
            changed[key] = {"added": sorted(map(str, added)), "removed": sorted(map(str, removed))}
    return changed


def live_gl_contexts() -> list[str]:
    """moderngl contexts anywhere in the process that were never released."""
    live = []
    for obj in gc.get_objects():
        cls = type(obj)
        if cls.__name__ == "Context" and cls.__module__ == "moderngl":
            if type(obj.mglo).__name__ != "InvalidObject":
                live.append(repr(obj))
    return live


def _site_packages() -> Path:
    """Where Blender unpacks extension wheels for this Python."""
    local = Path(bpy.utils.user_resource("EXTENSIONS", path=".local"))
    return local / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"


_BUNDLED_CHECK = """
import sys
sys.path.insert(0, sys.argv[1])
import glcontext, moderngl
kwargs = {"backend": "egl"} if sys.platform.startswith("linux") else {}
ctx = moderngl.create_standalone_context(require=410, **kwargs)
print(moderngl.__file__, glcontext.__file__, moderngl.__version__, ctx.version_code)
ctx.release()
"""


def bundled_wheels() -> dict:
    """The wheels Blender unpacked, and whether moderngl from them alone makes a context.

    A separate ``python -S`` (no site-packages, so not the test environment's own
    moderngl) imports moderngl and glcontext from the extension's site-packages only.
    """
    site = _site_packages()
    run = subprocess.run([sys.executable, "-S", "-c", _BUNDLED_CHECK, str(site)], capture_output=True, text=True)
    return {"site_packages": str(site), "contents": sorted(p.name for p in site.iterdir()) if site.is_dir() else [],
            "returncode": run.returncode, "output": (run.stdout + run.stderr).strip()}


def use(module, out_dir: Path) -> dict:
    """Extract the startup scene, render its depth, write and read the EXR: the extension works."""
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 64, 48, 100
    extract = importlib.import_module(f"{MODULE}.blender.extract")
    render = importlib.import_module(f"{MODULE}.core.render")
    output_files = importlib.import_module(f"{MODULE}.core.output_files")
    result = render.render_layers(extract.extract(scene), ["depth"])
    depth = result.layers["depth"][..., 0]
    path = out_dir / "depth.exr"
    output_files.write_multilayer(path, {"ViewLayer.Depth.Z": depth})
    back = output_files.read_channels(path)["ViewLayer.Depth.Z"]
    gl = importlib.import_module(f"{MODULE}.core.gl")
    return {"shape": list(depth.shape), "covered": int((depth < 1e9).sum()), "exr_round_trip": bool((back == depth).all()),
            "gl_context_made": gl._context is not None}


def main(zip_path: str, repo_dir: str, out_path: str) -> None:
    record = {"module": MODULE, "steps": []}
    out_dir = Path(tempfile.mkdtemp(dir=repo_dir, prefix=".probe-"))
    try:
        baseline = snapshot()
        repo = bpy.context.preferences.extensions.repos.new(
            name="GI Layers test", module=REPO, custom_directory=repo_dir, source="USER")
        installed = bpy.ops.extensions.package_install_files(repo=repo.module, filepath=zip_path, enable_on_install=False)
        record["install"] = sorted(installed)
        record["installed_files"] = sorted(p.name for p in (Path(repo_dir) / "gi_layers").iterdir())
        after_install = snapshot()
        record["steps"].append({"step": "installed", "changes": difference(baseline, after_install)})
        for round_ in (1, 2):
            module = addon_utils.enable(MODULE, default_set=True, handle_error=lambda exc: traceback.print_exc())
            if module is None:
                raise RuntimeError(f"addon_utils.enable({MODULE!r}) failed (traceback above)")
            step = {"step": f"enabled {round_}", "changes": difference(after_install, snapshot())}
            step["use"] = use(module, out_dir)
            step["changes after use"] = difference(after_install, snapshot())
            step["bundled_wheels"] = bundled_wheels()
            record["steps"].append(step)
            addon_utils.disable(MODULE, default_set=True, handle_error=lambda exc: traceback.print_exc())
            gl = sys.modules.get(f"{MODULE}.core.gl")
            record["steps"].append({
                "step": f"disabled {round_}",
                "changes": difference(after_install, snapshot()),
                "enabled_addons": sorted(a.module for a in bpy.context.preferences.addons),
                "gl_module_context_is_none": gl is not None and gl._context is None,
                "site_packages_after": sorted(p.name for p in _site_packages().iterdir()) if _site_packages().is_dir() else [],
                "live_gl_contexts": live_gl_contexts(),
            })
    except Exception:
        record["error"] = traceback.format_exc()
    Path(out_path).write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:4])
