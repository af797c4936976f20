"""The pass graph: passes declare what they need and make; a request runs only those.

A *resource* is anything a pass makes: a GL texture another pass samples (``gbuffer``)
or a *layer*, a numpy array the user can ask for (``depth``). Each resource has one
producer. Asking for layers walks back through the producers, so a pass no requested
layer depends on is never run, and nothing it would upload or build is touched.

A pass that picks between producers at run time (``ao``: one AO method, chosen from
what the frame's G-buffer shows) names what it may pick in ``may_need``; the plan lists
those passes as ``optional``, and the pass asks for its pick through ``frame.need``,
which runs the pick's producers then, each at most once per frame, so the others are
never run and a pick that another requested layer also needs is made once.

A need named ``input:<name>`` (``input:color``) is no pass' product but an array the
caller hands in (``render_layers(..., inputs={"color": image})``, ``--color FILE``);
planning a layer that needs an input the caller did not give is a user error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, ClassVar, Collection, Sequence

from .errors import GILayersError
from .gl_objects import GLObjects
from .params import Param, PassSettings, resolve
from .scene import SceneArrays


@dataclass(frozen=True)
class LayerSpec:
    """A user-facing layer and how it is stored in a multilayer EXR.

    ``exr_pass`` is the pass name Blender shows as a compositor socket; ``channels``
    are its channel suffixes (``ViewLayer.<exr_pass>.<channel>``). A layer with the
    meaning of a Cycles pass takes Cycles' name, which Blender 4.x wrote short
    (``exr_pass_blender_4``: "DiffDir" for 5.x's "Diffuse Direct").
    """

    name: str
    exr_pass: str
    channels: tuple[str, ...]
    description: str
    exr_pass_blender_4: str = ""

    def exr_pass_in(self, blender_version: tuple | None) -> str:
        """The pass name in files for that Blender version (None: the newest)."""
        if self.exr_pass_blender_4 and blender_version is not None and tuple(blender_version) < (5, 0, 0):
            return self.exr_pass_blender_4
        return self.exr_pass


INPUT_PREFIX = "input:"


@dataclass(frozen=True)
class InputSpec:
    """An image the caller provides: (H, W, C) at the camera's output size, row 0 on top."""

    name: str
    description: str  # completes "layer X needs ...": "a colour image"
    channels: tuple[int, ...]


INPUTS = {"color": InputSpec("color", "a colour image", (3, 4))}


def _need_outside_runner(resource: str):
    """``Frame.need`` of a frame no runner drives: only ``render.render_layers`` runs
    the producers a pass picks at run time."""
    raise GILayersError(f"{resource} was asked for at run time, but this frame is not being rendered by "
                        "render_layers, which runs the passes a pass picks")


@dataclass
class Frame:
    """Everything one render of one frame shares between its passes.

    ``resources`` holds what passes make for each other and for the caller (typed GPU
    state such as a ``GBuffer``, and layer arrays); every GL object among them is made
    through ``gpu``, so that ``release`` frees all of them and no pass frees its own.
    """

    scene: SceneArrays
    settings: dict = field(default_factory=dict)
    resources: dict = field(default_factory=dict)
    gpu: GLObjects = field(default_factory=GLObjects)
    notes: dict = field(default_factory=dict)  # counts for the report (e.g. skipped instances)
    warnings: dict = field(default_factory=dict)  # topic -> one line for the user (the report's warnings)
    inputs: dict = field(default_factory=dict)  # name -> caller's array (see INPUTS), checked
    # Layers the caller asked for: a pass making several may leave out the others.
    requested: frozenset = frozenset()
    # resource -> its value, running its producers first if they have not run (set by
    # the runner, ``render.render_layers``): how a pass gets one of its ``may_need``.
    need: Callable[[str], object] = _need_outside_runner
    # What passes chose at run time and why, for the report (``choices.<layer>``).
    choices: dict = field(default_factory=dict)

    @property
    def ao_distance(self) -> float:
        """The AO radius: the ``ao_distance`` setting, else the world's (as Cycles)."""
        return float(self.settings.get("ao_distance", self.scene.ao_distance))

    def release(self) -> None:
        """Free the GL objects made for this frame and forget its resources."""
        self.gpu.release()
        self.resources.clear()


class Pass:
    """One stage: a small class plus its shader files.

    Subclasses set ``name``, ``needs`` (resources read) and ``makes`` (resources
    written), and implement ``run``, which reads ``frame.resources[need]`` and stores
    each of ``makes`` there. ``may_need`` are resources of which ``run`` picks some at
    run time and gets through ``frame.need`` (only those are made). ``layers`` describes those of ``makes`` that are layers.
    ``Settings`` types the ``parameters`` for ``run`` (``settings(frame)``).
    """

    name: ClassVar[str]
    needs: ClassVar[tuple[str, ...]] = ()
    may_need: ClassVar[tuple[str, ...]] = ()
    makes: ClassVar[tuple[str, ...]] = ()
    layers: ClassVar[tuple[LayerSpec, ...]] = ()
    parameters: ClassVar[dict[str, Param]] = {}
    presets: ClassVar[dict[str, dict]] = {}
    Settings: ClassVar[type[PassSettings]] = PassSettings

    def run(self, frame: Frame) -> None:
        raise NotImplementedError

    @classmethod
    def values(cls, frame: Frame) -> dict:
        """This pass' parameter values for the frame: defaults < preset < settings."""
        return resolve(cls.name, cls.parameters, cls.presets, frame.settings)

    @classmethod
    def settings(cls, frame: Frame) -> PassSettings:
        """``values`` as the pass' ``Settings``."""
        return cls.Settings.from_values(cls.values(frame))


@dataclass(frozen=True)
class Plan:
    passes: tuple[type[Pass], ...]
    skipped: tuple[tuple[str, str], ...]
    layers: tuple[LayerSpec, ...]
    inputs: tuple[str, ...] = ()  # caller inputs the passes read
    # Passes a pass of ``passes`` may run through ``frame.need`` (its ``may_need``), and
    # only then: none of ``passes``.
    optional: tuple[type[Pass], ...] = ()


class PassGraph:
    """A set of pass classes indexed by what they make."""

    def __init__(self, passes: Sequence[type[Pass]]):
        self.passes = tuple(passes)
        self.producer: dict[str, type[Pass]] = {}
        self.layer_specs: dict[str, LayerSpec] = {}
        for p in self.passes:
            p.Settings.check(p.name, p.parameters)
            for made in p.makes:
                if made in self.producer:
                    raise ValueError(f"{made!r} is made by both {self.producer[made].name} and {p.name}")
                self.producer[made] = p
            for spec in p.layers:
                if spec.name not in p.makes:
                    raise ValueError(f"pass {p.name} describes layer {spec.name!r} it does not make")
                self.layer_specs[spec.name] = spec
            for need in p.may_need:
                if need.startswith(INPUT_PREFIX):
                    raise ValueError(f"pass {p.name} may need input {need!r}: inputs are planned, not picked")
            for need in p.needs:
                if need.startswith(INPUT_PREFIX) and need[len(INPUT_PREFIX):] not in INPUTS:
                    raise ValueError(f"pass {p.name} needs unknown input {need!r}; known: {', '.join(INPUTS)}")
        for p in self.passes:
            for need in p.may_need:
                if need not in self.producer:
                    raise ValueError(f"pass {p.name} may need {need!r}, which nothing makes")

    def plan(self, requested: Sequence[str], inputs: Collection[str] = ()) -> Plan:
        """Passes to run, in dependency order, for ``requested`` layer names.

        ``inputs`` names the caller's input arrays (``"color"``); a requested layer
        whose passes need an input not among them is refused.
        """
        if not requested:
            raise GILayersError(f"no layers requested; available: {', '.join(self.layer_specs)}")
        unknown = [name for name in requested if name not in self.layer_specs]
        if unknown:
            raise GILayersError(
                f"unknown layer(s) {', '.join(map(repr, unknown))}; available: {', '.join(self.layer_specs)}"
            )
        unknown = [name for name in inputs if name not in INPUTS]
        if unknown:
            raise GILayersError(f"unknown input(s) {', '.join(map(repr, unknown))}; known: {', '.join(INPUTS)}")
        order: list[type[Pass]] = []
        visiting: set[str] = set()
        used: dict[str, None] = {}

        def visit(resource: str, layer: str) -> None:
            if resource.startswith(INPUT_PREFIX):
                name = resource[len(INPUT_PREFIX):]
                if name not in inputs:
                    raise GILayersError(
                        f"layer {layer} needs {INPUTS[name].description}: pass --{name} FILE "
                        f"(Python: render_layers(..., inputs={{{name!r}: array}}))"
                    )
                used[name] = None
                return
            producer = self.producer.get(resource)
            if producer is None:
                raise ValueError(f"nothing makes resource {resource!r}")
            if producer in order:
                return
            if producer.name in visiting:
                raise ValueError(f"pass cycle through {producer.name}")
            visiting.add(producer.name)
            for need in producer.needs:
                visit(need, layer)
            visiting.discard(producer.name)
            order.append(producer)

        for name in dict.fromkeys(requested):
            visit(name, name)
        planned = list(order)
        for p in planned:
            for resource in p.may_need:
                visit(resource, resource)
        optional = tuple(p for p in order if p not in planned)
        skipped = tuple(
            (p.name, "no requested layer depends on it") for p in self.passes if p not in order
        )
        layers = tuple(self.layer_specs[name] for name in dict.fromkeys(requested))
        return Plan(tuple(planned), skipped, layers, tuple(used), optional)

    def producers(self, resource: str) -> tuple[type[Pass], ...]:
        """The passes that make ``resource``, in dependency order (what ``frame.need``
        runs, less those already run)."""
        order: list[type[Pass]] = []

        def visit(name: str) -> None:
            producer = self.producer[name]
            if producer not in order:
                for need in producer.needs:
                    if not need.startswith(INPUT_PREFIX):
                        visit(need)
                order.append(producer)

        visit(resource)
        return tuple(order)
