"""Diffuse families (paper, card, plastic, wood, ceramic, rubber): card, sheet (flat), dice,
battery, eraser (small), box, can (opaque); plate, folded_card (held out; flat), button (small,
flat), tall_box, cup (held out; opaque)."""

from __future__ import annotations

import math

from .colours import tint, vivid
from .materials import MATERIAL_DENSITY
from .parts import assemble, quat_axis, ring_of_boxes, shell_mass, solid_mass
from .spec import Part, make_spec, pick

# Each family generator: (split, seed, rng) -> ObjectSpec, all dimensions in metres. Families over the
# range the soft hand takes (object 5-80 mm across the jaws, 1-180 mm high), standing and lying; a
# family built in any frame is centred by `assemble`.


def card(split, seed, rng):
    lx, ly = rng.uniform(0.075, 0.09), rng.uniform(0.048, 0.058)
    lz = rng.uniform(0.0008, 0.0015)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return make_spec(split, "card", seed, "plastic", parts, (lx, ly, lz), solid_mass(lx * ly * lz, 1300), vivid(rng), friction=0.6)


def sheet(split, seed, rng):
    lx, ly = rng.uniform(0.07, 0.11), rng.uniform(0.05, 0.075)
    lz = rng.uniform(0.0005, 0.001)
    mat = "paper" if rng.uniform() < 0.7 else "cardboard"
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    rgba = tint(rng, (0.92, 0.92, 0.88), 0.06) if mat == "paper" else tint(rng, (0.65, 0.5, 0.33), 0.08)
    return make_spec(split, "sheet", seed, mat, parts, (lx, ly, lz), solid_mass(lx * ly * lz, 800), rgba, friction=0.7)


def dice(split, seed, rng):
    a = rng.uniform(0.014, 0.028)
    mat = "plastic" if rng.uniform() < 0.7 else "wood"
    parts = (Part("box", (a / 2, a / 2, a / 2)),)
    return make_spec(split, "dice", seed, mat, parts, (a, a, a), solid_mass(a ** 3, 900), vivid(rng), friction=0.7,
                     upright_prob=0.0)


def battery(split, seed, rng):
    r = rng.uniform(0.006, 0.009)
    L = rng.uniform(0.028, 0.04)
    q = quat_axis((0, 1, 0), math.pi / 2)
    parts = (Part("cylinder", (r, L), quat=q),)
    return make_spec(split, "battery", seed, "plastic", parts, (L, 2 * r, 2 * r), solid_mass(math.pi * r * r * L, 2500),
                     vivid(rng), friction=0.7)


def eraser(split, seed, rng):
    lx, ly, lz = rng.uniform(0.025, 0.04), rng.uniform(0.012, 0.02), rng.uniform(0.008, 0.012)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return make_spec(split, "eraser", seed, "rubber", parts, (lx, ly, lz), solid_mass(lx * ly * lz, 1200), vivid(rng), friction=0.9)


def box(split, seed, rng):
    lx, ly, lz = rng.uniform(0.03, 0.07), rng.uniform(0.04, 0.1), rng.uniform(0.03, 0.08)
    mat = ("cardboard", "plastic", "wood")[int(rng.integers(3))]
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return make_spec(split, "box", seed, mat, parts, (lx, ly, lz), solid_mass(lx * ly * lz, 300), vivid(rng), friction=0.8,
                     upright_prob=0.6)


def can(split, seed, rng):
    r = rng.uniform(0.022, 0.036)
    h = rng.uniform(0.05, 0.11)
    mat = ("ceramic", "plastic", "cardboard")[int(rng.integers(3))]
    parts = (Part("cylinder", (r, h)),)
    return make_spec(split, "can", seed, mat, parts, (2 * r, 2 * r, h), solid_mass(math.pi * r * r * h, 400), vivid(rng),
                     friction=0.8, upright_prob=0.6)


def plate(split, seed, rng):
    """Thin plate: a round coaster 40-80 mm or a 40-80 x 50-120 mm tile, 2-8 mm thick (flat)."""
    t = rng.uniform(0.002, 0.008)
    mat = pick(rng, ("wood", "ceramic", "plastic", "cardboard"))
    if rng.uniform() < 0.5:
        r = rng.uniform(0.02, 0.04)
        parts, dims, vol = (Part("cylinder", (r, t)),), (2 * r, 2 * r, t), math.pi * r * r * t
    else:
        lx, ly = rng.uniform(0.04, 0.08), rng.uniform(0.05, 0.12)
        parts, dims, vol = (Part("box", (lx / 2, ly / 2, t / 2)),), (lx, ly, t), lx * ly * t
    return make_spec(split, "plate", seed, mat, parts, dims, solid_mass(vol, MATERIAL_DENSITY[mat]), vivid(rng), friction=0.7)


def folded_card(split, seed, rng):
    """Folded card lying as a low tent: two 25-45 mm panels, 50-80 mm long, 0.8-1.2 mm thick,
    rising to 2-9.5 mm at the fold (flat)."""
    w, ln = rng.uniform(0.025, 0.045), rng.uniform(0.05, 0.08)
    t = rng.uniform(0.0008, 0.0012)
    a = rng.uniform(math.radians(3), math.asin(0.0085 / w))
    parts = []
    for s in (1, -1):
        q = quat_axis((0, 1, 0), s * a)
        parts.append(Part("box", (w / 2, ln / 2, t / 2), (s * w / 2 * math.cos(a), 0, -w / 2 * math.sin(a)), q))
    parts, dims = assemble(parts)
    mat = pick(rng, ("paper", "cardboard"))
    return make_spec(split, "folded_card", seed, mat, parts, dims, solid_mass(2 * w * ln * t, 800), vivid(rng), friction=0.7)


def button(split, seed, rng):
    """Plastic button: a disc 12-30 mm across, 2-4 mm thick (small, flat)."""
    r, t = rng.uniform(0.006, 0.015), rng.uniform(0.002, 0.004)
    return make_spec(split, "button", seed, "plastic", (Part("cylinder", (r, t)),), (2 * r, 2 * r, t),
                     solid_mass(math.pi * r * r * t, 1150), vivid(rng), friction=0.7)


def tall_box(split, seed, rng):
    """Tall carton (tea, toothpaste, cereal bar box): 30-70 x 40-90 mm, 100-180 mm high (lies 60%)."""
    lx, ly, lz = rng.uniform(0.03, 0.07), rng.uniform(0.04, 0.09), rng.uniform(0.10, 0.18)
    mat = pick(rng, ("cardboard", "cardboard", "plastic"))
    return make_spec(split, "tall_box", seed, mat, (Part("box", (lx / 2, ly / 2, lz / 2)),), (lx, ly, lz),
                     solid_mass(lx * ly * lz, 250), vivid(rng), friction=0.8, upright_prob=0.4)


def cup(split, seed, rng):
    """Cup with a handle: 56-76 mm across (plus the handle), 60-100 mm high, 5 mm walls (thinner
    ones let a dropped object tunnel in and lock), opaque."""
    r, h = rng.uniform(0.028, 0.038), rng.uniform(0.06, 0.10)
    tw, tf, n = 0.005, 0.005, 12
    rc = r - tw / 2
    hh = h * rng.uniform(0.45, 0.6)  # handle height
    parts = [Part("cylinder", (r - tw, tf), (0, 0, tf / 2)),
             *ring_of_boxes(n, rc, (tw / 2, rc * math.tan(math.pi / n) * 1.05, h / 2), z=h / 2),
             Part("box", (0.004, 0.005, hh / 2), (r + 0.012, 0, h * 0.55)),
             Part("box", (0.007, 0.005, 0.003), (r + 0.005, 0, h * 0.55 + hh / 2 - 0.003)),
             Part("box", (0.007, 0.005, 0.003), (r + 0.005, 0, h * 0.55 - hh / 2 + 0.003))]
    parts, dims = assemble(parts)
    mat = pick(rng, ("ceramic", "ceramic", "plastic"))
    return make_spec(split, "cup", seed, mat, parts, dims, shell_mass(r, h, 0.0035, 2300 if mat == "ceramic" else 1100),
                     vivid(rng), friction=0.8, upright_prob=0.8)
