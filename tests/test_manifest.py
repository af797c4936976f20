"""The extension manifest passes Blender's own extension validator."""

import shutil
import subprocess
import sys
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parent.parent


def test_manifest_validates_with_blenders_extension_tool(tmp_path):
    tool = next(Path(bpy.utils.resource_path("LOCAL")).rglob("bl_pkg/cli/blender_ext.py"))
    package = tmp_path / "gi_layers"
    shutil.copytree(ROOT / "gi_layers", package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "blender_manifest.toml", package)
    run = subprocess.run([sys.executable, str(tool), "validate", str(package)], capture_output=True, text=True)
    assert run.returncode == 0 and "Success" in run.stdout, run.stdout + run.stderr
    manifest = (ROOT / "blender_manifest.toml").read_text()
    assert 'id = "gi_layers"' in manifest and 'blender_version_min = "4.5.0"' in manifest
