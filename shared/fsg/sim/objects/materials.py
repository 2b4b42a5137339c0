"""Materials of the objects: each name's optical class (how the fuzzy-depth sensor and the RGB
compositing treat it: "transparent", "specular" or "diffuse") and the density of the solid
material (kg/m^3)."""

from __future__ import annotations

# material name -> optical class used by the sensor model ("transparent", "specular", "diffuse")
MATERIALS: dict[str, str] = {
    "glass": "transparent",
    "clear_plastic": "transparent",
    "steel": "specular",
    "chrome": "specular",
    "brass": "specular",
    "aluminium": "specular",
    "plastic": "diffuse",
    "paper": "diffuse",
    "wood": "diffuse",
    "ceramic": "diffuse",
    "rubber": "diffuse",
    "cardboard": "diffuse",
}


# material name -> density of the solid material, kg/m^3 (user meshes without a mass, plates)
MATERIAL_DENSITY: dict[str, float] = {
    "glass": 2500, "clear_plastic": 1200, "steel": 7850, "chrome": 7850, "brass": 8500, "aluminium": 2700,
    "plastic": 1100, "paper": 800, "wood": 600, "ceramic": 2300, "rubber": 1200, "cardboard": 700,
}


def optical_class(material: str) -> str:
    """Optical class ("transparent", "specular", "diffuse") of a material name (or a class name)."""
    if material in ("transparent", "specular", "diffuse"):
        return material
    try:
        return MATERIALS[material]
    except KeyError:
        raise ValueError(f"unknown material {material!r}; known: {sorted(MATERIALS)}") from None
