"""Simulated fuzzy-depth world (PyBullet) and the synthetic dataset generator.

Modules (pybullet is imported only by `scene`, `bodies`, `ur5`, `soft_gripper` and, to check a
mesh, `user_objects`; never at package import):

- `objects`: seeded procedural object families, materials, the fixed train / test / holdout split.
- `sensor`: the D435-class fuzzy-depth sensor model; `rgb_compositing`: the colour image of the
  materials; `sensor_fields`: the noise fields, blobs and normals both use; `stereo`: IR + SGBM.
- `scene`: `SimWorld`, the PyBullet world, on `layout` (table, basket, drop area, overhead
  camera), `bodies` (their PyBullet bodies), `gl_camera` and `sim_frame` (one capture).
- `labels`: geometric grasp labels (Cornell rectangles + heights) from the true height map.
- `dataset`: the `fsg data generate` generator; `dataset_scene`: one scene; `dataset_files`: the
  manifest and shards; `dataset_reader`: `load_dataset` / `iter_scenes`; preview and stats.
- `cli`: `register(subparsers)` adding the `fsg data` command group.

World layout (docs/sim.md): z up, table top z = 0, camera at (0, 0, 1.0) looking straight down,
640 x 480 D435 intrinsics, workspace |x|, |y| <= 0.15 m, basket centred at (0, 0.40, 0).
"""

GENERATOR_VERSION = "fsg-sim-6"  # 6: random-world table colours and patterns (fsg.sim.table_patterns), glass appearance (RGB, IR); 5: randomised world, heights along the table normal, holdout split; 4: realistic bowl mass; 3: clutter labels ignore objects below 4 mm
