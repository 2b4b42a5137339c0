"""Simulated fuzzy-depth world (PyBullet) and the synthetic dataset generator.

Modules (pybullet is imported only inside `scene` and `dataset`, never at package import):

- `objects`: seeded procedural object families, materials, the fixed train / test split.
- `sensor`: the D435-class fuzzy-depth sensor model and the RGB compositing of materials.
- `scene`: `SimWorld`, the PyBullet world (table, basket, objects, the overhead camera).
- `labels`: geometric grasp labels (Cornell rectangles + heights) from the true height map.
- `dataset`: `fsg data generate` shards, `load_dataset` / `iter_scenes`, preview and stats.
- `cli`: `register(subparsers)` adding the `fsg data` command group.

World layout (docs/sim.md): z up, table top z = 0, camera at (0, 0, 1.0) looking straight down,
640 x 480 D435 intrinsics, workspace |x|, |y| <= 0.15 m, basket centred at (0, 0.40, 0).
"""

GENERATOR_VERSION = "fsg-sim-6"  # 6: random-world table colours and patterns (fsg.sim.table_patterns), glass appearance (RGB, IR); 5: randomised world, heights along the table normal, holdout split; 4: realistic bowl mass; 3: clutter labels ignore objects below 4 mm
