"""Transparent families (glass and clear plastic; the sensor sees the table through them): glass,
bottle, jar, card_cover (flat), pen_holder (+ specular rim); tube, lid, tinted_bottle,
tall_bottle, stem_glass (held out), clear_box."""

from __future__ import annotations

import math

from .colours import glass_rgba, tint
from .parts import assemble, lay_along_x, ring_of_boxes, shell_mass, solid_mass
from .spec import Part, make_spec, pick

# Each family generator: (split, seed, rng) -> ObjectSpec, all dimensions in metres. Families over the
# range the soft hand takes (object 5-80 mm across the jaws, 1-180 mm high), standing and lying; a
# family built in any frame is centred by `assemble`.


def glass(split, seed, rng):
    r = rng.uniform(0.024, 0.038)
    h = rng.uniform(0.07, 0.12)
    taper = rng.uniform(0.75, 1.0)  # bottom radius / top radius: a stack of 2 cylinders
    parts = (Part("cylinder", (r * taper, h / 2), (0, 0, -h / 4)), Part("cylinder", (r, h / 2), (0, 0, h / 4)))
    mat = "glass" if rng.uniform() < 0.6 else "clear_plastic"
    return make_spec(split, "glass", seed, mat, parts, (2 * r, 2 * r, h), solid_mass(math.pi * r * r * h, 180),
                     glass_rgba(rng), friction=0.6, upright_prob=0.75)


def bottle(split, seed, rng):
    r = rng.uniform(0.022, 0.036)
    hb = rng.uniform(0.09, 0.15)
    rn = r * rng.uniform(0.35, 0.5)
    hn = rng.uniform(0.03, 0.05)
    h = hb + hn
    parts = (Part("cylinder", (r, hb), (0, 0, -h / 2 + hb / 2)),
             Part("cylinder", (rn, hn), (0, 0, h / 2 - hn / 2)))
    mat = "clear_plastic" if rng.uniform() < 0.6 else "glass"
    return make_spec(split, "bottle", seed, mat, parts, (2 * r, 2 * r, h), solid_mass(math.pi * r * r * hb, 120),
                     glass_rgba(rng), friction=0.6, upright_prob=0.5)


def jar(split, seed, rng):
    r = rng.uniform(0.028, 0.038)
    h = rng.uniform(0.05, 0.09)
    hl = rng.uniform(0.008, 0.014)
    parts = (Part("cylinder", (r, h - hl), (0, 0, -hl / 2)), Part("cylinder", (r * 1.02, hl), (0, 0, h / 2 - hl / 2)))
    return make_spec(split, "jar", seed, "glass", parts, (2.04 * r, 2.04 * r, h), solid_mass(math.pi * r * r * h, 250),
                     glass_rgba(rng), friction=0.6, upright_prob=0.85)


def card_cover(split, seed, rng):
    lx, ly = rng.uniform(0.06, 0.095), rng.uniform(0.045, 0.075)
    lz = rng.uniform(0.002, 0.006)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return make_spec(split, "card_cover", seed, "clear_plastic", parts, (lx, ly, lz), solid_mass(lx * ly * lz, 1100),
                     glass_rgba(rng), friction=0.5)


def pen_holder(split, seed, rng):
    """A transparent square tube (open-ish top shown as a hollow: 4 walls + a floor)."""
    a = rng.uniform(0.045, 0.07)
    h = rng.uniform(0.07, 0.10)
    t = 0.004
    parts = [Part("box", (a / 2, a / 2, t / 2), (0, 0, -h / 2 + t / 2))]
    for sx, sy, hx, hy in ((1, 0, t / 2, a / 2), (-1, 0, t / 2, a / 2), (0, 1, a / 2, t / 2), (0, -1, a / 2, t / 2)):
        parts.append(Part("box", (hx, hy, h / 2), (sx * (a / 2 - t / 2), sy * (a / 2 - t / 2), 0)))
    return make_spec(split, "pen_holder", seed, "glass", parts, (a, a, h), solid_mass(4 * a * h * t, 2500),
                     glass_rgba(rng), friction=0.6, upright_prob=0.8, extra_categories=("specular",))


def tube(split, seed, rng):
    """Transparent test / sample tube, 5-20 mm across, 50-150 mm long; a round-bottom tube and
    most flat-foot ones lie (canonical pose along x), the others stand."""
    r = rng.uniform(0.0025, 0.010)
    h = rng.uniform(0.05, 0.15)
    round_bottom = rng.uniform() < 0.5
    parts = [Part("cylinder", (r, h - (r if round_bottom else 0.0)), (0, 0, r / 2 if round_bottom else 0.0)),
             Part("cylinder", (r + 0.0007, 0.002), (0, 0, h / 2 - 0.001))]  # lip at the open end
    if round_bottom:
        parts.append(Part("sphere", (r,), (0, 0, -h / 2 + r)))
    lying = round_bottom or rng.uniform() < 0.6 or h > 12 * r
    parts, dims = assemble(lay_along_x(parts) if lying else parts)
    mat = pick(rng, ("glass", "clear_plastic"))
    return make_spec(split, "tube", seed, mat, parts, dims, shell_mass(r, h, 0.0008, 2500), glass_rgba(rng),
                     friction=0.6, upright_prob=1.0 if lying else 0.8)


def lid(split, seed, rng):
    """Clear plastic lid: a disc 30-77 mm across, 1.2-2 mm thick, with a 3-8 mm rim."""
    r = rng.uniform(0.015, 0.0385)
    t = rng.uniform(0.0012, 0.002)
    hr = rng.uniform(0.003, 0.008)
    tw, n = 0.0012, 12
    rc = r - tw / 2
    parts = [Part("cylinder", (r, t), (0, 0, hr - t / 2)),
             *ring_of_boxes(n, rc, (tw / 2, rc * math.tan(math.pi / n) * 1.05, hr / 2), z=hr / 2)]
    parts, dims = assemble(parts)
    return make_spec(split, "lid", seed, "clear_plastic", parts, dims,
                     solid_mass(math.pi * r * r * t + 2 * math.pi * r * hr * tw, 1200), glass_rgba(rng), friction=0.6,
                     upright_prob=0.8)


def _bottle_parts(r, hb, neck_r, neck_h, shoulder_h):
    """Body, shoulder and neck cylinders of a bottle standing on z (its base at z = 0)."""
    return [Part("cylinder", (r, hb), (0, 0, hb / 2)),
            Part("cylinder", (0.5 * (r + neck_r), shoulder_h), (0, 0, hb + shoulder_h / 2)),
            Part("cylinder", (neck_r, neck_h), (0, 0, hb + shoulder_h + neck_h / 2))]


def tinted_bottle(split, seed, rng):
    """Amber, green, blue or brown glass bottle, 40-72 mm across, 110-180 mm high (lies 40%)."""
    r = rng.uniform(0.02, 0.036)
    hb = rng.uniform(0.07, 0.125)
    hs, hn = rng.uniform(0.012, 0.02), rng.uniform(0.025, 0.035)
    parts, dims = assemble(_bottle_parts(r, hb, r * rng.uniform(0.35, 0.45), hn, hs))
    base = pick(rng, ((0.55, 0.32, 0.08), (0.15, 0.45, 0.20), (0.15, 0.30, 0.60), (0.35, 0.22, 0.10)))
    rgba = tint(rng, base, 0.05, alpha=float(rng.uniform(0.45, 0.7)))
    return make_spec(split, "tinted_bottle", seed, "glass", parts, dims, shell_mass(r, hb, 0.0015, 2500), rgba,
                     friction=0.6, upright_prob=0.6)


def tall_bottle(split, seed, rng):
    """Clear PET water bottle, 50-80 mm across, 150-180 mm high (lies half the time)."""
    r = rng.uniform(0.025, 0.04)
    h = rng.uniform(0.15, 0.18)
    hs, hn = rng.uniform(0.02, 0.035), rng.uniform(0.018, 0.025)
    parts, dims = assemble(_bottle_parts(r, h - hs - hn, rng.uniform(0.012, 0.015), hn, hs))
    return make_spec(split, "tall_bottle", seed, "clear_plastic", parts, dims, shell_mass(r, h, 0.0005, 1380),
                     glass_rgba(rng), friction=0.6, upright_prob=0.5)


def stem_glass(split, seed, rng):
    """Wine glass: 5 mm foot disc, 8-12 mm stem, bowl 56-80 mm across; 95-165 mm high (lies 40%)."""
    rf, tf = rng.uniform(0.025, 0.035), 0.005
    rs, hs = rng.uniform(0.004, 0.006), rng.uniform(0.04, 0.08)
    rb, hb = rng.uniform(0.028, 0.04), rng.uniform(0.05, 0.08)
    parts = [Part("cylinder", (rf, tf), (0, 0, tf / 2)), Part("cylinder", (rs, hs), (0, 0, tf + hs / 2)),
             Part("cylinder", (rb * 0.6, hb * 0.3), (0, 0, tf + hs + hb * 0.15)),
             Part("cylinder", (rb, hb * 0.7), (0, 0, tf + hs + hb * 0.65))]
    parts, dims = assemble(parts)
    mass = shell_mass(rb, hb, 0.0012, 2500) + solid_mass(math.pi * (rf * rf * tf + rs * rs * hs), 2500)
    return make_spec(split, "stem_glass", seed, "glass", parts, dims, mass, glass_rgba(rng), friction=0.6,
                     upright_prob=0.6)


def clear_box(split, seed, rng):
    """Clear plastic box (food container, case), 30-80 x 40-120 mm, 15-70 mm high."""
    lx, ly, lz = rng.uniform(0.03, 0.08), rng.uniform(0.04, 0.12), rng.uniform(0.015, 0.07)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    shell = 2 * (lx * ly + lx * lz + ly * lz) * 0.001
    return make_spec(split, "clear_box", seed, "clear_plastic", parts, (lx, ly, lz), solid_mass(shell, 1200),
                     glass_rgba(rng), friction=0.6, upright_prob=0.7)
