"""Run inside a real Blender (``blender -b --python make_scene.py -- OUT.blend``): the
tier's shot, made with the installed extension's own operators.

A box on a floor, the camera moving and turning between frames 1 and 2 (so each frame
is evaluated anew), Cycles at 1 sample on a transparent film, 32-bit EXR output, GI
Layers enabled with "Multiply AO into Image", and a File Output node writing the
Render Layers image, so the test can check composite = image x AO per frame.
"""

import sys

import bpy
from mathutils import Vector

out = sys.argv[sys.argv.index("--") + 1]
scene = bpy.context.scene
for ob in list(bpy.data.objects):  # the startup file's cube, light and camera
    bpy.data.objects.remove(ob)
scene.world = bpy.data.worlds.new("World")
scene.world.light_settings.distance = 1.0
bpy.ops.mesh.primitive_plane_add(size=6)
bpy.ops.mesh.primitive_cube_add(size=1, location=(0, 0, 0.5))
camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
scene.collection.objects.link(camera)
scene.camera = camera
for frame, x in ((1, 3.0), (2, -3.0)):
    camera.location = (x, -4.0, 3.0)
    camera.rotation_euler = (Vector((0, 0, 0.3)) - camera.location).to_track_quat("-Z", "Y").to_euler()
    camera.keyframe_insert("location", frame=frame)
    camera.keyframe_insert("rotation_euler", frame=frame)
scene.frame_start, scene.frame_end = 1, 2
scene.frame_set(1)
render = scene.render
render.resolution_x, render.resolution_y, render.resolution_percentage = 64, 48, 100
render.engine = "CYCLES"
scene.cycles.samples, scene.cycles.use_denoising = 1, False
render.film_transparent = True
if hasattr(render.image_settings, "media_type"):
    render.image_settings.media_type = "IMAGE"
render.image_settings.file_format, render.image_settings.color_depth = "OPEN_EXR", "32"
render.filepath = "//render/f_"

settings = bpy.context.view_layer.gi_layers
settings.enabled = True
settings.preset = "LOW"
settings.layer_depth = True
settings.output_directory = "//gilayers/"
bpy.ops.wm.save_as_mainfile(filepath=out)  # "//" paths need the file's folder
assert bpy.ops.gi_layers.multiply_ao() == {"FINISHED"}

tree = scene.compositing_node_group if hasattr(scene, "compositing_node_group") else scene.node_tree
layers = next(n for n in tree.nodes if n.bl_idname == "CompositorNodeRLayers")
image_out = tree.nodes.new("CompositorNodeOutputFile")
if hasattr(image_out.format, "media_type"):
    image_out.format.media_type = "IMAGE"
image_out.format.file_format, image_out.format.color_depth = "OPEN_EXR", "32"
if hasattr(image_out, "file_output_items"):  # Blender 5.x
    image_out.directory, image_out.file_name = "//image/", "image_"
    image_out.file_output_items.new("RGBA", "Image")
else:
    image_out.base_path = "//image/image_"
    image_out.file_slots.new("Image")
image_out.location = (layers.location.x, layers.location.y + 250)
tree.links.new(layers.outputs["Image"], image_out.inputs["Image"])
bpy.ops.wm.save_as_mainfile(filepath=out)
print("made", out)
