"""Specular (metal) families: bowl, spoon, metal_cap, key (flat, small), coin (flat, small); fork,
knife, wrench (held out), foil, crown_cap, metal_can, nut (held out), screw (steel, brass or nylon)."""

from __future__ import annotations

import math

from .colours import metal_rgba, vivid
from .parts import (
    assemble,
    lay_along_x,
    parts_volume,
    quat_axis,
    quat_mul,
    ring_of_boxes,
    rotate_parts,
    shell_mass,
    solid_mass,
)
from .spec import Part, make_spec, pick

# Each family generator: (split, seed, rng) -> ObjectSpec, all dimensions in metres. Families over the
# range the soft hand takes (object 5-80 mm across the jaws, 1-180 mm high), standing and lying; a
# family built in any frame is centred by `assemble`.


def bowl(split, seed, rng):
    """A small stainless bowl: floor disc and a ring of wall segments (outer diameter <= 80 mm)."""
    r = rng.uniform(0.03, 0.04)
    h = rng.uniform(0.025, 0.045)
    t = 0.003
    n = 14
    parts = [Part("cylinder", (r * 0.7, t), (0, 0, -h / 2 + t / 2))]
    seg = 2 * r * math.tan(math.pi / n) * 1.05
    flare = math.atan2(r * 0.3, h)  # walls lean outwards
    parts += ring_of_boxes(n, r * 0.85, (t / 2, seg / 2, h / 2 / math.cos(flare)), tilt=flare)
    kind = "steel" if rng.uniform() < 0.7 else "chrome"
    # 0.8 mm sheet steel (the collision walls are thicker): 60-90 g like a small stainless bowl
    return make_spec(split, "bowl", seed, kind, parts, (2 * r, 2 * r, h), solid_mass(2 * math.pi * r * (h + 0.5 * r) * 0.0008, 7800),
                     metal_rgba(rng, kind), friction=0.5, upright_prob=0.9)


def spoon(split, seed, rng):
    L = rng.uniform(0.11, 0.16)
    rb = rng.uniform(0.015, 0.02)
    hw = rng.uniform(0.005, 0.008)
    hz = rng.uniform(0.003, 0.005)
    zb = rng.uniform(0.008, 0.012)
    lh = L - 2 * rb
    parts = (Part("cylinder", (rb, zb), (L / 2 - rb, 0, 0)),
             Part("box", (lh / 2, hw, hz / 2), (-L / 2 + lh / 2, 0, -zb / 2 + hz / 2)))
    kind = "steel" if rng.uniform() < 0.6 else "chrome"
    return make_spec(split, "spoon", seed, kind, parts, (L, 2 * rb, zb), solid_mass(lh * 2 * hw * hz + math.pi * rb * rb * zb * 0.3, 7800),
                     metal_rgba(rng, kind), friction=0.5)


def metal_cap(split, seed, rng):
    r = rng.uniform(0.012, 0.03)
    h = rng.uniform(0.006, 0.02)
    kind = ("aluminium", "steel", "brass")[int(rng.integers(3))]
    parts = (Part("cylinder", (r, h)),)
    return make_spec(split, "metal_cap", seed, kind, parts, (2 * r, 2 * r, h), solid_mass(math.pi * r * r * h, 1500),
                     metal_rgba(rng, kind), friction=0.5, upright_prob=0.9)


def key(split, seed, rng):
    rh = rng.uniform(0.009, 0.014)
    lb = rng.uniform(0.025, 0.04)
    wb = rng.uniform(0.006, 0.009)
    t = rng.uniform(0.0018, 0.003)
    L = 2 * rh + lb
    parts = (Part("cylinder", (rh, t), (-L / 2 + rh, 0, 0)),
             Part("box", (lb / 2, wb / 2, t / 2), (L / 2 - lb / 2, 0, 0)),
             Part("box", (lb / 5, wb / 2 * 0.6, t / 2), (L / 2 - lb / 2, wb * 0.55, 0)))
    kind = "brass" if rng.uniform() < 0.5 else "steel"
    return make_spec(split, "key", seed, kind, parts, (L, 2 * rh, t), solid_mass(math.pi * rh * rh * t + lb * wb * t, 8500),
                     metal_rgba(rng, kind), friction=0.5)


def coin(split, seed, rng):
    r = rng.uniform(0.009, 0.015)
    t = rng.uniform(0.0015, 0.003)
    kind = ("brass", "steel", "aluminium")[int(rng.integers(3))]
    parts = (Part("cylinder", (r, t)),)
    return make_spec(split, "coin", seed, kind, parts, (2 * r, 2 * r, t), solid_mass(math.pi * r * r * t, 8000),
                     metal_rgba(rng, kind), friction=0.5)


def _metal(rng, kinds=("steel", "chrome")):
    kind = pick(rng, kinds)
    return kind, metal_rgba(rng, kind)


def fork(split, seed, rng):
    """Steel fork lying flat, 140-190 mm long, 18-26 mm across the tines, 2-3.5 mm thick, its head
    bent up 4-10 deg: 6-15 mm high (specular; flat when < 10 mm)."""
    L = rng.uniform(0.14, 0.19)
    wh, t = rng.uniform(0.008, 0.014), rng.uniform(0.002, 0.0035)
    wt, lt = rng.uniform(0.018, 0.026), 0.3 * L
    lh, ln, lb = 0.55 * L, 0.08 * L, 0.07 * L
    x_neck = lh + ln
    parts = [Part("box", (lh / 2, wh / 2, t / 2), (lh / 2, 0, 0)),
             Part("box", (ln / 2, 0.003, t / 2), (lh + ln / 2, 0, 0))]
    head = [Part("box", (lb / 2, wt / 2, t / 2), (x_neck + lb / 2, 0, 0))]
    for k in range(4):
        y = (-1.5 + k) * (wt - 0.0025) / 3
        head.append(Part("box", (lt / 2, 0.00125, t / 2), (x_neck + lb + lt / 2, y, 0)))
    bend = quat_axis((0, 1, 0), -rng.uniform(math.radians(4), math.radians(10)))
    parts, dims = assemble(parts + rotate_parts(head, bend, (x_neck, 0, -t / 2)))
    kind, rgba = _metal(rng)
    return make_spec(split, "fork", seed, kind, parts, dims, solid_mass(parts_volume(parts), 7800), rgba, friction=0.5)


def knife(split, seed, rng):
    """Table knife lying flat: 1.5-2.5 mm blade 14-22 mm wide with a round tip, 6-10 mm handle;
    170-220 mm long (flat + specular)."""
    L = rng.uniform(0.17, 0.22)
    bw, bt = rng.uniform(0.014, 0.022), rng.uniform(0.0015, 0.0025)
    hw, ht = rng.uniform(0.012, 0.018), rng.uniform(0.006, 0.0095)
    lh, lb = 0.45 * L, 0.55 * L - bw / 2
    parts = [Part("box", (lh / 2, hw / 2, ht / 2), (lh / 2, 0, ht / 2)),
             Part("box", (lb / 2, bw / 2, bt / 2), (lh + lb / 2, 0, bt / 2)),
             Part("cylinder", (bw / 2, bt), (lh + lb, 0, bt / 2))]
    parts, dims = assemble(parts)
    kind, rgba = _metal(rng)
    return make_spec(split, "knife", seed, kind, parts, dims, solid_mass(parts_volume(parts), 7800), rgba, friction=0.5)


def wrench(split, seed, rng):
    """Combination spanner lying flat: 90-160 mm handle 10-16 mm wide, an open jaw at one end and a
    ring at the other (22-36 mm heads), 4-8 mm thick (flat + specular)."""
    lh, wh = rng.uniform(0.09, 0.16), rng.uniform(0.010, 0.016)
    t = rng.uniform(0.004, 0.007)
    d = rng.uniform(0.022, 0.036)  # head size
    tw = 0.3 * d  # wall of the heads
    parts = [Part("box", (lh / 2, wh / 2, t / 2))]
    x0 = -lh / 2 - d / 2  # open jaw: a back and two prongs
    parts += [Part("box", (tw / 2, d / 2, t / 2), (x0 + d / 2 - tw / 2, 0, 0)),
              Part("box", (d / 2 - tw / 2, tw / 2, t / 2), (x0 - tw / 2, d / 2 - tw / 2, 0)),
              Part("box", (d / 2 - tw / 2, tw / 2, t / 2), (x0 - tw / 2, -d / 2 + tw / 2, 0))]
    rc, n = d / 2 - tw / 2, 8
    ring = ring_of_boxes(n, rc, (tw / 2, rc * math.tan(math.pi / n) * 1.1, t / 2))
    parts += [Part(p.kind, p.size, (p.pos[0] + lh / 2 + d / 2 - tw / 2, p.pos[1], p.pos[2]), p.quat) for p in ring]
    parts, dims = assemble(parts)
    kind, rgba = _metal(rng, ("chrome", "steel"))
    return make_spec(split, "wrench", seed, kind, parts, dims, solid_mass(parts_volume(parts), 7850), rgba, friction=0.5)


def foil(split, seed, rng):
    """Crumpled aluminium foil: 3-6 overlapping 1 mm patches tilted up to 6-26 deg (a crumple
    amplitude per object), 30-65 mm across, 4-25 mm high (specular; flat when < 10 mm high)."""
    parts = []
    amp = rng.uniform(0.1, 0.45)
    for _ in range(int(rng.integers(3, 7))):
        half = (rng.uniform(0.010, 0.022), rng.uniform(0.008, 0.018), 0.0005)
        pos = (rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(0.0, 0.01 * amp))
        tilt = quat_mul(quat_axis((1, 0, 0), rng.uniform(-amp, amp)), quat_axis((0, 1, 0), rng.uniform(-amp, amp)))
        q = quat_mul(quat_axis((0, 0, 1), rng.uniform(-math.pi, math.pi)), tilt)
        parts.append(Part("box", half, pos, q))
    parts, dims = assemble(parts)
    return make_spec(split, "foil", seed, "aluminium", parts, dims, solid_mass(parts_volume(parts) * 0.1, 2700),
                     metal_rgba(rng, "aluminium"), friction=0.6)


def crown_cap(split, seed, rng):
    """Crown bottle cap: a 25-32 mm disc with 15 crimped flutes, 5-7 mm high (specular, flat, small)."""
    r = rng.uniform(0.0125, 0.016)
    h = rng.uniform(0.005, 0.007)
    t, n = 0.001, 15
    parts = [Part("cylinder", (r, t), (0, 0, h - t / 2)),
             *ring_of_boxes(n, r - 0.0006, (0.0006, (r - 0.0006) * math.tan(math.pi / n) * 1.05, h / 2), z=h / 2,
                            tilt=math.radians(8))]
    parts, dims = assemble(parts)
    kind, rgba = _metal(rng, ("steel", "aluminium", "brass"))
    return make_spec(split, "crown_cap", seed, kind, parts, dims, solid_mass(math.pi * r * r * t * 2, 7800), rgba,
                     friction=0.5, upright_prob=0.6)


def metal_can(split, seed, rng):
    """Aluminium drink can (standard, slim or tall): 52-68 mm across, 95-170 mm high (lies 40%)."""
    r, h = pick(rng, ((0.033, rng.uniform(0.095, 0.125)), (0.0265, rng.uniform(0.12, 0.145)),
                      (0.033, rng.uniform(0.15, 0.17))))
    r += rng.uniform(-0.001, 0.001)
    e = 0.006
    parts, dims = assemble([Part("cylinder", (r * 0.88, e), (0, 0, e / 2)),
                            Part("cylinder", (r, h - 2 * e), (0, 0, h / 2)),
                            Part("cylinder", (r * 0.85, e), (0, 0, h - e / 2))])
    return make_spec(split, "metal_can", seed, "aluminium", parts, dims, shell_mass(r, h, 0.0005, 2700),
                     metal_rgba(rng, "aluminium"), friction=0.5, upright_prob=0.6)


def nut(split, seed, rng):
    """Hex nut: 8-24 mm across the flats, 3.5-12 mm thick, a hole of half its size (specular, small)."""
    s = rng.uniform(0.008, 0.024)
    h = rng.uniform(0.0035, min(0.012, 0.8 * s))
    rh = 0.25 * s
    tw = s / 2 - rh
    parts, dims = assemble(ring_of_boxes(6, (s / 2 + rh) / 2, (tw / 2, s / 2 * math.tan(math.pi / 6), h / 2)))
    kind, rgba = _metal(rng, ("steel", "steel", "brass"))
    area = 2 * math.sqrt(3) * (s / 2) ** 2 - math.pi * rh * rh
    return make_spec(split, "nut", seed, kind, parts, dims, solid_mass(area * h, 7850), rgba, friction=0.5,
                     upright_prob=0.85)


def screw(split, seed, rng):
    """Screw or bolt lying: 3-6 mm shaft 12-36 mm long, a head of 2-2.6 times its diameter
    (small; steel or brass is specular, nylon diffuse; flat when the head is < 10 mm)."""
    r, ln = rng.uniform(0.0015, 0.003), rng.uniform(0.012, 0.036)
    rh, th = r * rng.uniform(2.0, 2.6), rng.uniform(0.0015, 0.003)
    parts, dims = assemble(lay_along_x([Part("cylinder", (r, ln), (0, 0, ln / 2)),
                                        Part("cylinder", (rh, th), (0, 0, ln + th / 2))]))
    mat = pick(rng, ("steel", "steel", "brass", "plastic"))
    rgba = vivid(rng) if mat == "plastic" else metal_rgba(rng, mat)
    return make_spec(split, "screw", seed, mat, parts, dims, solid_mass(parts_volume(parts), 7850 if mat != "plastic" else 1150),
                     rgba, friction=0.6)
