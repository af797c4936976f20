"""Every pass of GI Layers, in one graph. A new pass is one module here plus shaders."""

from ..graph import PassGraph
from . import ao_auto
from .ao_auto import AOAutoPass
from .depth_darkening import ColorDarkenedPass, DepthDarkeningPass
from .diffuse import DiffusePass
from .diffuse_ss import DiffuseSSPass
from .gbuffer import DepthLayerPass, GBufferPass, NormalLayerPass
from .gtao import GTAOPass
from .guard_band import GuardBandPass
from .hbao import HBAOPass
from .offscreen import ScreenVisibilityPass
from .raytrace import RAY_REACH, AORTPass, GridPass, SurfacesPass
from .reflections import ReflectionRTPass
from .shadows import ShadowRTPass
from .ssao import SSAOPass

GRAPH = PassGraph([GBufferPass, DepthLayerPass, NormalLayerPass, ScreenVisibilityPass, GuardBandPass, SSAOPass, HBAOPass, DepthDarkeningPass, ColorDarkenedPass, GTAOPass,
                   GridPass, SurfacesPass, AORTPass, ShadowRTPass, ReflectionRTPass, DiffusePass, DiffuseSSPass, AOAutoPass])

# What the grid must cover for ``ao``: its pick's rays, when it picks a ray-traced method.
RAY_REACH[AOAutoPass.name] = ao_auto.reach
