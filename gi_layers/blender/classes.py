"""Registering a part's Blender classes (operators, panels, property groups): one way for
every part of the add-on.

Both directions skip classes already in the wanted state, so a part whose registration
failed half-way can be unregistered (``gi_layers/__init__.py`` undoes the parts it
registered) and registering twice does nothing.
"""

import bpy


def register(classes) -> None:
    for cls in classes:
        if not getattr(cls, "is_registered", False):
            bpy.utils.register_class(cls)


def unregister(classes) -> None:
    for cls in reversed(classes):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
