"""Errors a user can act on.

Every failure that comes from the input (scene, camera, layer names, paths) is a
``GILayersError`` with a message that says what to change; the CLI prints it without a
traceback and exits with status 2. Anything else is a bug and keeps its traceback.
"""


class GILayersError(Exception):
    """Bad input or an unusable environment, explained in the message."""


class SceneError(GILayersError):
    """The scene cannot be rendered as given (no camera, no geometry, NaN positions...)."""


class GLContextError(GILayersError):
    """No OpenGL 4.1+ context could be created."""


class OutputError(GILayersError):
    """An output file cannot be written."""
