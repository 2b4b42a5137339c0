"""FSG: Fuzzy-depth Soft Grasping, the core library shared by the services, the CLI and the tests.

The runtime modules (geometry, schemas, keys, frames, primitives, preprocess, postprocess)
need neither torch nor pybullet; `fsg.model` / `fsg.train` need torch, `fsg.sim` needs pybullet.
"""

__version__ = "0.1.0"
SCHEMA_VERSION = 1
