"""A soft two-finger gripper for PyBullet, modelled as compliant multi-link fingers.

The paper's TSS hand has two pneumatic soft joints and two soft fingers; its two useful
properties are passive deformation against the environment (fingertips pressed on the table
bend instead of blocking the arm) and adaptation to the object with a bounded force. Model:

- a palm (the flange side) and, per finger, a force-limited slide along the closing axis (the
  pneumatic soft joint: one pressure command gives a bounded squeeze force, `max_force` at
  pressure 1), then two short rigid links (proximal, distal) on spring-like revolute joints:
  low-force position control towards a rest curl that grows with pressure (the pneumatic
  finger bends inwards), yielding when a contact torque exceeds `joint_torque`.
- high-friction finger pads (silicone, mu about 1.2), light links (tens of grams).
- a scoop nail per fingertip: a thin plate leaning inwards from the tip's inner edge (the paper's
  fingernails); pressed on the table its tip is the finger's lowest point and a thin object's rim
  (a 1.5 mm coin) rides up its ramp when the fingers close.

Gripper frame (= the frame mounted on the UR5 `tool0`): origin at the palm's flange face,
+z from the flange towards the fingertips, +x the closing axis (right finger at +x). The TCP is
the midpoint between the fingertips of the straight fingers, `tcp_offset` metres along +z.
Openings are the gap between the finger pads' inner faces, metres.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p


@dataclass(frozen=True)
class SoftGripperParams:
    """Dimensions (m), masses (kg), forces (N), torques (N m) of the soft gripper."""

    palm_size: tuple[float, float, float] = (0.10, 0.045, 0.02)
    palm_mass: float = 0.35
    finger_thickness: float = 0.012  # along the closing axis
    finger_width: float = 0.024  # across the closing axis
    proximal_length: float = 0.050
    distal_length: float = 0.040
    link_mass: float = 0.015
    max_opening: float = 0.11  # pad gap when fully open
    max_force: float = 3.0  # squeeze force per finger at pressure 1
    slide_speed: float = 0.20  # m/s, closing / opening speed of the soft joints
    joint_torque: float = 0.5  # yield torque of the finger's spring joints
    joint_gain: float = 0.25  # position gain of the spring joints (stiffness)
    # Rest angles (rad, + inwards) of the spring joints at pressure 0 and their change at
    # pressure 1: the proximal joints lean the fingers slightly inwards ("\\ /"), so pressed on
    # the table they bend further in, and the nail at each fingertip is their lowest point:
    # closing along the table it slides under a flat object's rim and lifts it (paper Fig. 4).
    # (A distal curl of 0.10 rad made the nail corner the first contact on every object.)
    proximal_rest: float = 0.05
    proximal_pressure_curl: float = 0.0
    distal_rest: float = 0.0
    distal_pressure_curl: float = 0.0
    # Thin stiff nail plate at each fingertip. Its end face rises nail_thickness * sin(nail_angle)
    # above the table: 1 mm gives 0.9 mm, under the rim of a 1 mm card, so the rim meets the
    # nail's ramp (the 2 mm plate of session 2 met cards with a 1.8 mm wall and lifted them only
    # by cutting into them, the same PyBullet tunnelling that then kept them on the nail).
    # Needs the executor's 2 physics substeps (`SimAdapter.physics_substeps`).
    nail_thickness: float = 0.001
    nail_protrusion: float = 0.003  # how far the nail extends beyond the distal segment
    # nail_angle > 0: the nail is a thin plate of `nail_length` leaning inwards by this angle
    # (rad, from the finger axis) from the fingertip's inner edge, a scoop / spatula nail: its
    # tip, pressed on the table, is the lowest point and a thin object's rim rides up its ramp.
    nail_angle: float = 1.1
    nail_length: float = 0.008
    pad_friction: float = 1.2
    pad_spinning_friction: float = 0.002  # torsional friction coefficient (PyBullet multiplies both bodies')
    open_margin: float = 0.02  # opening beyond the planned width when approaching

    slider_height: float = 0.008

    @property
    def tcp_offset(self) -> float:
        """Flange-to-fingertip distance along the gripper z of the straight fingers (m)."""
        return self.palm_size[2] + self.slider_height + self.proximal_length + self.distal_length + self.nail_protrusion

    @property
    def finger_length(self) -> float:
        return self.proximal_length + self.distal_length + self.nail_protrusion

    def tip_inset(self, pressure: float = 0.0) -> float:
        """How far (m) each fingertip's inner edge sits inwards of its slide at the rest curl."""
        a1 = self.proximal_rest + self.proximal_pressure_curl * pressure
        a2 = a1 + self.distal_rest + self.distal_pressure_curl * pressure
        inset = self.proximal_length * np.sin(a1) + (self.distal_length + self.nail_protrusion) * np.sin(a2)
        if self.nail_angle > 0:
            inset += self.nail_length * np.sin(self.nail_angle) * np.cos(a2)
        return inset


def _box(size, xyz, rgba=(0.85, 0.85, 0.88, 1.0)):
    s = " ".join(f"{v:.5f}" for v in size)
    o = " ".join(f"{v:.5f}" for v in xyz)
    c = " ".join(f"{v:.3f}" for v in rgba)
    return (f'<visual><origin xyz="{o}"/><geometry><box size="{s}"/></geometry>'
            f'<material name="m{hashlib.md5(c.encode()).hexdigest()[:6]}"><color rgba="{c}"/></material></visual>'
            f'<collision><origin xyz="{o}"/><geometry><box size="{s}"/></geometry></collision>')


def _inertial(mass, size):
    x, y, z = size
    ixx, iyy, izz = (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)
    return (f'<inertial><origin xyz="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx:.3e}" ixy="0" ixz="0" iyy="{iyy:.3e}" iyz="0" izz="{izz:.3e}"/></inertial>')


def _nail(P: SoftGripperParams, sx: float) -> str:
    """Visual + collision of the nail on the distal link of the finger on side sx (+1 right)."""
    t, w = P.finger_thickness, P.finger_width
    rgba = (0.9, 0.9, 0.9, 1)
    if P.nail_angle <= 0:  # a straight rim along the inner face, protruding beyond the tip
        nail = (P.nail_thickness, w, 0.010 + P.nail_protrusion)
        return _box(nail, (-sx * (t - P.nail_thickness) / 2, 0, P.distal_length + P.nail_protrusion - nail[2] / 2), rgba)
    L, a = P.nail_length, P.nail_angle
    # plate axis from the inner edge of the tip, leaning inwards by a; its far end lies
    # nail_protrusion beyond the distal segment's end
    tip = np.array([-sx * (t / 2 + L * np.sin(a)), 0.0, P.distal_length + P.nail_protrusion])
    centre = tip - np.array([-sx * np.sin(a), 0.0, np.cos(a)]) * L / 2
    size = (P.nail_thickness, w, L)
    s_ = " ".join(f"{v:.5f}" for v in size)
    o = " ".join(f"{v:.5f}" for v in centre)
    rpy = f"0 {-sx * a:.5f} 0"
    c = " ".join(f"{v:.3f}" for v in rgba)
    return (f'<visual><origin xyz="{o}" rpy="{rpy}"/><geometry><box size="{s_}"/></geometry>'
            f'<material name="m{hashlib.md5(c.encode()).hexdigest()[:6]}"><color rgba="{c}"/></material></visual>'
            f'<collision><origin xyz="{o}" rpy="{rpy}"/><geometry><box size="{s_}"/></geometry></collision>')


def gripper_urdf(params: SoftGripperParams = SoftGripperParams()) -> str:
    """URDF text of the soft gripper (see the module docstring for its frame)."""
    P = params
    t, w = P.finger_thickness, P.finger_width
    pz = P.palm_size[2]
    half_open = P.max_opening / 2
    parts = ['<?xml version="1.0"?><robot name="fsg_soft_gripper">',
             f'<link name="palm">{_inertial(P.palm_mass, P.palm_size)}'
             f'{_box(P.palm_size, (0, 0, pz / 2), (0.25, 0.25, 0.28, 1))}</link>']
    for side, sx in (("left", -1.0), ("right", 1.0)):
        slider = (t, w, P.slider_height)
        prox = (t, w, P.proximal_length)
        dist = (t, w, P.distal_length)
        # Positive slide = opening (away from the centre); positive bend = inwards.
        parts += [
            f'<joint name="{side}_slide" type="prismatic"><parent link="palm"/><child link="{side}_base"/>'
            f'<origin xyz="{sx * t / 2:.5f} 0 {pz:.5f}"/><axis xyz="{sx} 0 0"/>'
            f'<limit lower="0" upper="{half_open:.5f}" effort="{P.max_force}" velocity="{P.slide_speed}"/>'
            f'<dynamics damping="0.5"/></joint>',
            f'<link name="{side}_base">{_inertial(P.link_mass, slider)}{_box(slider, (0, 0, 0.004))}</link>',
            f'<joint name="{side}_proximal" type="revolute"><parent link="{side}_base"/>'
            f'<child link="{side}_proximal"/><origin xyz="0 0 {P.slider_height:.5f}"/><axis xyz="0 {-sx} 0"/>'
            f'<limit lower="-0.8" upper="0.9" effort="{P.joint_torque}" velocity="6"/>'
            f'<dynamics damping="0.01"/></joint>',
            f'<link name="{side}_proximal">{_inertial(P.link_mass, prox)}'
            f'{_box(prox, (0, 0, P.proximal_length / 2), (0.95, 0.55, 0.25, 1))}</link>',
            f'<joint name="{side}_distal" type="revolute"><parent link="{side}_proximal"/>'
            f'<child link="{side}_distal"/><origin xyz="0 0 {P.proximal_length:.5f}"/><axis xyz="0 {-sx} 0"/>'
            f'<limit lower="-0.8" upper="1.0" effort="{P.joint_torque}" velocity="6"/>'
            f'<dynamics damping="0.01"/></joint>',
            f'<link name="{side}_distal">{_inertial(P.link_mass, dist)}'
            f'{_box(dist, (0, 0, P.distal_length / 2), (0.95, 0.45, 0.2, 1))}'
            f'{_nail(P, sx)}</link>',
        ]
    parts.append("</robot>")
    return "".join(parts)


def _urdf_file(params: SoftGripperParams) -> Path:
    text = gripper_urdf(params)
    base = os.environ.get("FSG_CACHE_DIR") or os.path.join(tempfile.gettempdir(), f"fsg-cache-{os.getuid()}")
    d = Path(base) / "urdf"
    d.mkdir(parents=True, exist_ok=True)
    out = d / f"soft_gripper_{hashlib.sha1(text.encode()).hexdigest()[:12]}.urdf"
    if not out.exists():
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, out)
    return out


@dataclass(frozen=True)
class GripperReading:
    """opening: current pad gap (m); pressure 0..1 commanded; closing: True while a close is
    commanded; blocked: closing but the pads stopped before meeting (something is between)."""

    opening: float
    pressure: float
    closing: bool
    blocked: bool


class SoftGripper:
    """The soft gripper body in a PyBullet client; mount it on an arm link or let it float."""

    def __init__(self, client: int, params: SoftGripperParams = SoftGripperParams(),
                 position=(0.0, 0.0, 0.5), orientation=(1.0, 0.0, 0.0, 0.0)):
        self.client = client
        self.params = params
        self.body = p.loadURDF(str(_urdf_file(params)), position, orientation,
                               flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        idx = {p.getJointInfo(self.body, j, physicsClientId=client)[1].decode(): j
               for j in range(p.getNumJoints(self.body, physicsClientId=client))}
        self.slides = [idx["left_slide"], idx["right_slide"]]
        self.bends = [idx["left_proximal"], idx["left_distal"], idx["right_proximal"], idx["right_distal"]]
        self.tips = [idx["left_distal"], idx["right_distal"]]
        self.constraint: int | None = None
        self._pressure = 0.0
        self._closing = False
        self._target_half = params.max_opening / 2
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=client)):
            p.changeDynamics(self.body, link, lateralFriction=params.pad_friction,
                             spinningFriction=params.pad_spinning_friction,
                             rollingFriction=0.0, frictionAnchor=True, physicsClientId=client)
        for j in self.slides:
            p.resetJointState(self.body, j, params.max_opening / 2, physicsClientId=client)
        for j, rest in zip(self.bends, self._rest_angles(0.0), strict=True):
            p.resetJointState(self.body, j, rest, physicsClientId=client)
        self._apply()

    # ------------------------------------------------------------------ mounting
    def mount(self, parent_body: int, parent_link: int) -> None:
        """Fix the palm to a link (e.g. the UR5 tool0): gripper frame = link frame."""
        pos, orn = p.getLinkState(parent_body, parent_link, computeForwardKinematics=True,
                                  physicsClientId=self.client)[4:6]
        p.resetBasePositionAndOrientation(self.body, pos, orn, physicsClientId=self.client)
        self.constraint = p.createConstraint(parent_body, parent_link, self.body, -1, p.JOINT_FIXED,
                                             [0, 0, 0], [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        p.changeConstraint(self.constraint, maxForce=5000, physicsClientId=self.client)
        for link in range(-1, p.getNumJoints(parent_body, physicsClientId=self.client)):
            for own in range(-1, p.getNumJoints(self.body, physicsClientId=self.client)):
                p.setCollisionFilterPair(parent_body, self.body, link, own, 0, physicsClientId=self.client)

    def float_at(self, position, orientation) -> None:
        """Hold the palm at a world pose with a fixed constraint (a floating gripper)."""
        if self.constraint is None:
            p.resetBasePositionAndOrientation(self.body, position, orientation, physicsClientId=self.client)
            self.constraint = p.createConstraint(self.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                                 list(position), childFrameOrientation=list(orientation),
                                                 physicsClientId=self.client)
        p.changeConstraint(self.constraint, list(position), list(orientation), maxForce=500,
                           physicsClientId=self.client)

    # ------------------------------------------------------------------ command
    def open(self, width: float | None = None) -> None:
        """Release and pre-shape the opening to `width` + margin (m), clamped to the maximum."""
        P = self.params
        gap = P.max_opening if width is None else min(P.max_opening, max(0.0, width + P.open_margin))
        self._target_half = min(P.max_opening / 2, gap / 2 + P.tip_inset(0.0))
        self._pressure = 0.0
        self._closing = False
        self._apply()

    def close(self, pressure: float = 1.0) -> None:
        """Close with a pressure command in (0, 1]: squeeze force pressure * max_force per finger."""
        self._pressure = float(min(1.0, max(0.0, pressure)))
        self._closing = True
        self._target_half = 0.0
        self._apply()

    def _apply(self) -> None:
        P = self.params
        force = P.max_force * (self._pressure if self._closing else 1.0)
        for j in self.slides:
            p.setJointMotorControl2(self.body, j, p.POSITION_CONTROL, targetPosition=self._target_half,
                                    force=force, maxVelocity=P.slide_speed, positionGain=0.3,
                                    velocityGain=1.0, physicsClientId=self.client)
        angles = self._rest_angles(self._pressure if self._closing else 0.0)
        for j, curl in zip(self.bends, angles, strict=True):
            p.setJointMotorControl2(self.body, j, p.POSITION_CONTROL, targetPosition=curl,
                                    force=P.joint_torque, maxVelocity=6.0, positionGain=P.joint_gain,
                                    velocityGain=1.0, physicsClientId=self.client)

    def _rest_angles(self, pressure: float) -> list[float]:
        P = self.params
        prox = P.proximal_rest + P.proximal_pressure_curl * pressure
        dist = P.distal_rest + P.distal_pressure_curl * pressure
        return [prox, dist, prox, dist]  # order of self.bends

    # ------------------------------------------------------------------ state
    def opening(self) -> float:
        return float(sum(s[0] for s in p.getJointStates(self.body, self.slides, physicsClientId=self.client)))

    def reading(self) -> GripperReading:
        gap = self.opening()
        return GripperReading(gap, self._pressure, self._closing, self._closing and gap > 0.002)

    def fingertip_positions(self) -> np.ndarray:
        """World positions (2 x 3, m) of the fingertip ends (left, right)."""
        out = []
        for j in self.tips:
            pos, orn = p.getLinkState(self.body, j, computeForwardKinematics=True,
                                      physicsClientId=self.client)[4:6]
            R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            out.append(np.array(pos) + R @ np.array([0, 0, self.params.distal_length + self.params.nail_protrusion]))
        return np.array(out)

    def touching(self, body: int) -> bool:
        """True when a finger link touches `body`."""
        pts = p.getContactPoints(self.body, body, physicsClientId=self.client)
        return any(pt[3] >= 0 for pt in pts)
