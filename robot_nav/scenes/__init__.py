"""Scenes: spec (JSON), procedural apartments, R2V floor-plan import, navigable grid, meshes, registry.

Public surface (import from the submodules; this package imports nothing heavy on its own):
- `robot_nav.scenes.spec`: SceneSpec, Wall, DoorOpening, Floor, Room, SceneObject,
  load_scene_spec, save_scene_spec
- `robot_nav.scenes.navgrid`: NavGrid, build_navgrid
- `robot_nav.scenes.build`: build_scene
- `robot_nav.scenes.registry`: list_scenes, load_named_spec, resolve_scene, SceneInfo
- `robot_nav.scenes.procedural`: generate_apartment; `robot_nav.scenes.floorplan`: import_floorplan
- `robot_nav.scenes.render`: render_topdown, write_topdown_png
"""
