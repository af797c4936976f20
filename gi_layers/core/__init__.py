"""Blender-free core: scene arrays -> GL passes -> layer arrays.

Nothing under ``gi_layers.core`` may import ``bpy``: the core runs, and is tested, in a
plain Python with numpy and moderngl, the way glTF-Blender-IO keeps its format code
apart from its Blender side.
"""
