"""User objects for the simulation: a YAML or JSON file of meshes (`--objects-file FILE`).

The file holds a list of objects (or a mapping with the list under "objects"), each

    name          unique, letters / digits / `_ . -`, not a built-in family name; it becomes the
                  object's family and its shape id "user/<name>" (what the sim reset accepts)
    mesh          an OBJ file, or a URDF whose first link's visual mesh (else its collision mesh)
                  is used with that element's <origin> and scale; path relative to the file
    scale         mesh units -> metres: a number or [sx, sy, sz] (default 1; 0.001 for millimetres)
    material      one of `fsg.sim.MATERIALS` (decides how the fuzzy-depth sensor sees it)
    mass_kg       optional; else the URDF's <inertial><mass>, else the mesh volume (closed mesh; its
                  convex hull otherwise) times MATERIAL_DENSITY: give it for hollow objects whose
                  mesh is their outer surface
    upright_prob  optional, 0..1 (default 1): probability of dropping it in the mesh's own pose
    rgba          optional [r, g, b, a], 0..1 (default: from the material, seeded by the name)

Canonical pose: the mesh frame (z up), the body origin at the centre of its bounding box, as for
the built-in objects; categories follow from geometry and material (`fsg.sim.objects.spec.categories_of`).
PyBullet collides with the mesh's convex hull. Every entry is checked before anything runs
(file, mesh readable by PyBullet, material, numbers, names, size for the hand: some horizontal
width <= HAND_OPENING_M, height <= MAX_HEIGHT_M); all problems are raised together as one
`ObjectsFileError`, a line per problem: "objects[2] 'mug2': material: unknown 'glas'; one of ...".
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np

from .objects import FAMILIES, MESH_FAMILIES, ObjectSpec, Part, read_obj
from .objects.colours import glass_rgba, metal_rgba, vivid
from .objects.materials import MATERIAL_DENSITY, MATERIALS, optical_class
from .objects.parts import assemble, part_points, quat_axis, quat_mul, quat_zy, solid_mass
from .objects.spec import categories_of

HAND_OPENING_M = 0.10  # the soft hand's opening: an object needs a horizontal width <= this
MAX_HEIGHT_M = 0.18  # tallest object the hand and camera layout take
MIN_SIZE_M = 0.005  # largest dimension at least this (a mesh in metres given in millimetres?)
MIN_HEIGHT_M = 0.0005
FIELDS = ("name", "mesh", "scale", "material", "mass_kg", "upright_prob", "rgba")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
_FRICTION = {"transparent": 0.6, "specular": 0.5, "diffuse": 0.8}


class ObjectsFileError(ValueError):
    """A bad objects file; `problems` lists one message per bad field (the object and the field)."""

    def __init__(self, path, problems: list[str]):
        self.problems = list(problems)
        super().__init__(f"objects file {path}:\n  " + "\n  ".join(self.problems))


class _Bad(Exception):
    def __init__(self, field: str, msg: str):
        super().__init__(f"{field}: {msg}")


def load_objects_file(path) -> list[ObjectSpec]:
    """The objects of a YAML (.yaml / .yml) or JSON file as `ObjectSpec`s (split "user", seed 0),
    in file order; `ObjectsFileError` lists every bad entry."""
    path = Path(path)
    entries = _read(path)
    problems, specs, seen = [], [], {}
    for i, entry in enumerate(entries):
        errs: list[str] = []
        spec = _entry(entry, path.parent, errs)
        name = entry.get("name") if isinstance(entry, dict) else None
        label = f"objects[{i}]" + (f" {name!r}" if isinstance(name, str) and name else "")
        if isinstance(name, str) and name in seen:
            errs.append(f"name: duplicate {name!r} (also objects[{seen[name]}])")
        elif isinstance(name, str):
            seen[name] = i
        problems += [f"{label}: {e}" for e in errs]
        if not errs:
            specs.append(spec)
    if not entries:
        problems.append("no objects (a list of {name, mesh, material, ...})")
    if problems:
        raise ObjectsFileError(path, problems)
    return specs


def _read(path: Path) -> list:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ObjectsFileError(path, [f"cannot read: {exc}"]) from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            try:
                import yaml
            except ImportError:  # pyyaml is a dev dependency only
                raise ObjectsFileError(path, ["YAML needs pyyaml (pip install pyyaml); or write JSON"]) from None
            data = yaml.safe_load(text)
    except ObjectsFileError:
        raise
    except Exception as exc:  # noqa: BLE001 (json / yaml syntax errors)
        raise ObjectsFileError(path, [f"not valid {'JSON' if path.suffix.lower() == '.json' else 'YAML'}: {exc}"]) \
            from None
    if isinstance(data, dict) and "objects" in data:
        data = data["objects"]
    if not isinstance(data, list):
        raise ObjectsFileError(path, [f"expected a list of objects, got {type(data).__name__}"])
    return data


def _entry(e, base: Path, errs: list[str]):
    """The ObjectSpec of one entry, or None with its problems appended to errs."""
    if not isinstance(e, dict):
        errs.append(f"expected a mapping of {', '.join(FIELDS)}, got {type(e).__name__}")
        return None
    for k in sorted(set(e) - set(FIELDS)):
        errs.append(f"{k}: unknown field; known: {', '.join(FIELDS)}")
    values = {}
    for field, check in (("name", _name), ("material", _material), ("scale", _scale), ("mass_kg", _mass_kg),
                         ("upright_prob", _upright), ("rgba", _rgba)):
        try:
            values[field] = check(e.get(field))
        except _Bad as exc:
            errs.append(str(exc))
    try:
        mesh, scale, quat, urdf_mass = _mesh(e.get("mesh"), base, values.get("scale"))
    except _Bad as exc:
        errs.append(str(exc))
        return None
    if errs:
        return None
    part = Part("mesh", scale, (0.0, 0.0, 0.0), quat, mesh=str(mesh))
    try:
        parts, dims = assemble((part,))
        _check_size(part_points(part)[:, :2], dims)
    except _Bad as exc:
        errs.append(str(exc))
        return None
    name, material = values["name"], values["material"]
    mass = values["mass_kg"] or urdf_mass or solid_mass(_volume(mesh, scale), MATERIAL_DENSITY[material])
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    opt = optical_class(material)
    rgba = values["rgba"] or (glass_rgba(rng) if opt == "transparent" else
                              metal_rgba(rng, material) if opt == "specular" else vivid(rng))
    return ObjectSpec(
        shape_id=f"user/{name}", family=name, categories=categories_of(material, dims), material=material,
        dims=dims, height_m=dims[2], mass=float(mass), rgba=tuple(float(c) for c in rgba),
        friction=_FRICTION[opt], parts=parts, seed=0, split="user", upright_prob=values["upright_prob"])


# ----------------------------------------------------------------------------- fields

def _number(field: str, v, what: str = "a positive number") -> float:
    """A positive finite number; a numeric string too (YAML 1.1 reads `1e-3` as a string)."""
    try:
        x = float(v) if isinstance(v, str) else v
    except ValueError:
        x = None
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
        raise _Bad(field, f"{what} expected, got {v!r}")
    return float(x)


def _name(v) -> str:
    if v is None or v == "":
        raise _Bad("name", "missing")
    if not isinstance(v, str) or not _NAME.match(v):
        raise _Bad("name", f"{v!r}: 1-64 letters, digits, '_', '.', '-' expected")
    if v in FAMILIES or v in MESH_FAMILIES:
        raise _Bad("name", f"{v!r} is a built-in object family; choose another")
    return v


def _material(v) -> str:
    if v is None:
        raise _Bad("material", f"missing; one of {', '.join(sorted(MATERIALS))}")
    if v not in MATERIALS:
        raise _Bad("material", f"unknown {v!r}; one of {', '.join(sorted(MATERIALS))}")
    return v


def _scale(v) -> tuple[float, float, float]:
    if v is None:
        return (1.0, 1.0, 1.0)
    if isinstance(v, (list, tuple)):
        if len(v) != 3:
            raise _Bad("scale", f"a number or [sx, sy, sz] expected, got {v!r}")
        return tuple(_number("scale", x) for x in v)
    s = _number("scale", v, "a positive number or [sx, sy, sz]")
    return (s, s, s)


def _mass_kg(v) -> float | None:
    return None if v is None else _number("mass_kg", v, "a positive mass in kg")


def _upright(v) -> float:
    if v is None:
        return 1.0
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
        raise _Bad("upright_prob", f"a probability 0..1 expected, got {v!r}")
    return float(v)


def _rgba(v):
    if v is None:
        return None
    ok = isinstance(v, (list, tuple)) and len(v) == 4 and all(
        isinstance(c, (int, float)) and not isinstance(c, bool) and 0.0 <= c <= 1.0 for c in v)
    if not ok:
        raise _Bad("rgba", f"[r, g, b, a] in 0..1 expected, got {v!r}")
    return tuple(float(c) for c in v)


# ----------------------------------------------------------------------------- meshes

def _mesh(v, base: Path, scale):
    """(OBJ path, scale xyz, quaternion xyzw, URDF mass or None) of the entry's mesh field."""
    if not isinstance(v, str) or not v:
        raise _Bad("mesh", "missing (an .obj or .urdf path relative to the objects file)")
    path = (base / v).resolve()
    if not path.is_file():
        raise _Bad("mesh", f"no such file {v!r} ({path})")
    quat, mass = (0.0, 0.0, 0.0, 1.0), None
    if path.suffix.lower() == ".urdf":
        path, urdf_scale, quat, mass = _urdf_mesh(path, v)
        if scale is not None:
            scale = tuple(a * b for a, b in zip(scale, urdf_scale, strict=True))
    elif path.suffix.lower() != ".obj":
        raise _Bad("mesh", f"{v!r} is neither an OBJ (.obj) nor a URDF (.urdf) file")
    try:
        verts, faces = read_obj(str(path), faces=True)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise _Bad("mesh", f"cannot read {path.name}: {exc}") from None
    if len(verts) < 4 or not faces:
        raise _Bad("mesh", f"{path.name} has {len(verts)} vertices and {len(faces)} faces: not a solid mesh")
    if not np.all(np.isfinite(verts)):
        raise _Bad("mesh", f"{path.name} has non-finite vertices")
    if any(i < 0 or i >= len(verts) for f in faces for i in f):
        raise _Bad("mesh", f"{path.name} has a face with a vertex index out of range")
    if scale is not None:
        _pybullet_check(path, scale)
    return path, scale, quat, mass


def _urdf_mesh(path: Path, given: str):
    """Mesh file, scale, rotation of the first link's visual (else collision) mesh and its mass."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise _Bad("mesh", f"cannot parse URDF {given!r}: {exc}") from None
    link = root.find("link")
    if link is None:
        raise _Bad("mesh", f"URDF {given!r} has no <link>")
    elem = next((el for el in (link.find("visual"), link.find("collision"))
                 if el is not None and el.find("geometry/mesh") is not None), None)
    if elem is None:
        raise _Bad("mesh", f"the first link {link.get('name', '?')!r} of URDF {given!r} has no visual or collision mesh")
    m = elem.find("geometry/mesh")
    fn = (m.get("filename") or "").removeprefix("file://")
    if not fn or fn.startswith("package://"):
        raise _Bad("mesh", f"URDF {given!r}: mesh filename {fn!r}: a path relative to the URDF expected")
    try:
        scale = tuple(float(x) for x in (m.get("scale") or "1 1 1").split())
        origin = elem.find("origin")
        rpy = [float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
        inertial = link.find("inertial/mass")
        mass = float(inertial.get("value")) if inertial is not None else None
    except (TypeError, ValueError) as exc:
        raise _Bad("mesh", f"URDF {given!r}: bad number: {exc}") from None
    if len(scale) != 3 or min(scale) <= 0 or len(rpy) != 3:
        raise _Bad("mesh", f"URDF {given!r}: mesh scale needs 3 positive numbers, origin rpy 3 angles")
    mesh = (path.parent / fn).resolve()
    if not mesh.is_file():
        raise _Bad("mesh", f"URDF {given!r}: no such mesh file {fn!r} ({mesh})")
    if mesh.suffix.lower() != ".obj":
        raise _Bad("mesh", f"URDF {given!r}: mesh {fn!r} is not an OBJ (.obj) file")
    # URDF rpy: fixed-axis roll, pitch, yaw = R_z(yaw) R_y(pitch) R_x(roll)
    q = quat_mul(quat_zy(rpy[2], rpy[1]), quat_axis((1, 0, 0), rpy[0]))
    return mesh, scale, q, (mass if mass and mass > 0 else None)


def _pybullet_check(path: Path, scale) -> None:
    import pybullet as pb

    c = pb.connect(pb.DIRECT)
    try:
        if pb.createCollisionShape(pb.GEOM_MESH, fileName=str(path), meshScale=list(scale), physicsClientId=c) < 0:
            raise _Bad("mesh", f"PyBullet cannot load {path.name}")
    except pb.error as exc:
        raise _Bad("mesh", f"PyBullet cannot load {path.name}: {exc}") from None
    finally:
        pb.disconnect(physicsClientId=c)


def _check_size(xy: np.ndarray, dims) -> None:
    """Raise when no horizontal width fits the hand, or the object is too tall / too small (m)."""
    a = np.radians(np.arange(0.0, 180.0, 1.0))
    proj = xy @ np.stack([np.cos(a), np.sin(a)])
    width = float((proj.max(axis=0) - proj.min(axis=0)).min())
    hint = " (check scale: mesh units -> metres)"
    if width > HAND_OPENING_M:
        raise _Bad("mesh", f"too large for the hand: narrowest horizontal width {width:.3f} m > the "
                           f"{HAND_OPENING_M:.2f} m opening{hint}")
    if dims[2] > MAX_HEIGHT_M:
        raise _Bad("mesh", f"too tall for the hand: {dims[2]:.3f} m high > {MAX_HEIGHT_M:.2f} m{hint}")
    if max(dims) < MIN_SIZE_M or dims[2] < MIN_HEIGHT_M:
        raise _Bad("mesh", f"too small: {' x '.join(f'{d * 1000:.2f}' for d in dims)} mm{hint}")


def _volume(path: Path, scale) -> float:
    """Volume (m^3) of the scaled mesh: signed volume when every edge joins two faces (closed),
    else that of the convex hull (what PyBullet collides with)."""
    v, faces = read_obj(str(path), faces=True)
    v = v * np.asarray(scale)
    edges: dict[tuple[int, int], int] = {}
    vol = 0.0
    for f in faces:
        for k in range(len(f)):
            e = tuple(sorted((f[k], f[(k + 1) % len(f)])))
            edges[e] = edges.get(e, 0) + 1
        for k in range(1, len(f) - 1):  # fan triangulation
            vol += float(np.dot(v[f[0]], np.cross(v[f[k]], v[f[k + 1]]))) / 6.0
    if edges and all(n == 2 for n in edges.values()) and abs(vol) > 0:
        return abs(vol)
    from scipy.spatial import ConvexHull

    try:
        return float(ConvexHull(v).volume)
    except Exception:  # noqa: BLE001 (flat or degenerate point set)
        return 0.0
