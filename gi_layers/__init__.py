"""GI Layers: AO and GI layers from GL passes, for Blender's compositor.

``gi_layers.core`` is Blender-free; ``gi_layers.blender`` and this module's register hooks are
the Blender side, importing bpy only when Blender calls them, so the core can be
imported (and tested) without Blender.

``register`` adds the extraction engine, the view layer settings, the operators (render,
compositor node, bake), the View Layer Properties panels and the render handler; ``unregister`` removes each of
them in reverse order and frees the GL context, so disabling and re-enabling the
extension leaves nothing behind.
"""


def _parts():
    from .blender import bake_operator, extract, operators, properties, render_integration, ui

    return (extract, properties, operators, bake_operator, ui, render_integration)


def register():
    registered = []
    try:
        for part in _parts():
            part.register()
            registered.append(part)
    except BaseException:  # a half-registered add-on cannot be disabled cleanly
        for part in reversed(registered):
            part.unregister()
        raise


def unregister():
    from .core import gl

    for part in reversed(_parts()):
        part.unregister()
    gl.release()
