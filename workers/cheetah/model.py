"""Load the Cheetah MJCF with a world's spring stiffness, foot friction and calibration constants applied
(seed 001, sections 4, 7, 8; issue 14).

The static file ``models/cheetah/cheetah.xml`` holds the robot; this module edits it through ``mujoco.MjSpec``
before compiling, so that the campaign's world settings (fore/hind spring stiffness in N/m, foot friction and
the model's unpublished constants of ``CALIBRATION``) reach the physics, and caches one compiled ``MjModel``
per world in the process. A constant at its default leaves the file's value untouched, so a world at its
defaults compiles to exactly the model the file describes.

Every world uses elliptic friction cones with ``impratio`` 10 (in the MJCF): with MuJoCo's default pyramidal
cones and impratio 1 a loaded foot creeps (about 2 cm in 0.3 s under a sideways load of a fifth of the normal
force at friction 1), which ODE's Coulomb friction in the report's Webots model does not do. "Infinite"
friction (the report's coefficient -1, section 8.1) is a foot friction of ``INFINITE_FRICTION`` with
``INFINITE_IMPRATIO`` and stiffer foot contacts.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from models import model_path
from workers.servo import ServoBank

#: The CPG's leg order (Righetti & Ijspeert; seed 001 Fig. 5): left fore, right fore, left hind, right hind.
LEGS: tuple[str, ...] = ("LF", "RF", "LH", "RH")
FORELIMB: tuple[bool, ...] = (True, True, False, False)

#: Friction coefficient standing in for the report's "infinite" friction (any negative world value).
INFINITE_FRICTION = 20.0
#: Ratio of frictional to normal constraint impedance in the infinite-friction world (MuJoCo's ``impratio``).
INFINITE_IMPRATIO = 20.0
#: Foot contact solref (time constant, damping ratio) in the infinite-friction world: stiffer than default.
INFINITE_SOLREF = (0.005, 1.0)

#: Body length used for body lengths per second, m (see models/cheetah/README.md).
BODY_LENGTH = 0.235


@dataclass(frozen=True)
class Calibration:
    """One unpublished model constant that a world may set (issue 14; models/cheetah/README.md, "Calibration
    constants"): its value in ``cheetah.xml`` (the default) and its physical bounds."""

    default: float
    low: float
    high: float
    unit: str
    #: Why the bounds are what they are, in one line (the task's error message quotes it).
    why: str

    def allows(self, value: float) -> bool:
        return self.low <= value <= self.high


#: The Cheetah's unpublished constants that a world may set, by world key, with the values of ``cheetah.xml``
#: as defaults. The reasons for every default and bound are in models/cheetah/README.md, "Calibration
#: constants (issue 14)".
CALIBRATION: dict[str, Calibration] = {
    "torso_mass": Calibration(
        0.53,
        0.40,
        0.65,
        "kg",
        "frame and electronics: the robot weighs 0.78-1.23 kg, about Cheetah-cub's 1.1 kg; heavier sit down",
    ),
    "servo_block_mass": Calibration(
        0.08, 0.05, 0.10, "kg", "a leg's hip and knee servos: two RC servos of 25-50 g each"
    ),
    "segment_fore": Calibration(
        0.050,
        0.047,
        0.052,
        "m",
        "legs (3 segments, hind 1.2 x) of 0.141-0.156 m fore, 0.169-0.187 m hind (data sheet C.2); shorter"
        " fore legs are too light for the hip servo's loop",
    ),
    "spring_attach": Calibration(
        0.70,
        0.40,
        0.75,
        "fraction of the thigh from the hip",
        "0.40 is the first model's lever; beyond 0.75 the -12 mm retraction nears the knee's stop",
    ),
    "spring_damping": Calibration(
        15.0,
        2.0,
        60.0,
        "N s/m",
        "the legs' damping ratio 0.01-0.7: from a bare steel spring to just under critical",
    ),
    "com_offset_x": Calibration(
        0.0,
        -0.02,
        0.03,
        "m, positive = forward",
        "the hind legs carry 58-80 % of the weight, around the 67-75 % that the report's spring ratios imply",
    ),
    "track_width": Calibration(
        0.19, 0.14, 0.22, "m", "hips outboard of the 0.10 m body, on shoulder brackets of at most 6 cm"
    ),
    "knee_horn_radius": Calibration(
        0.010,
        0.006,
        0.015,
        "m",
        "RC servo horn holes 6-15 mm from the shaft; a longer horn cannot hold -12 mm against 5000 N/m",
    ),
}

#: The hip and knee servos' maximum torque, N m (seed 001, 4.2: "0.95Nm for all joints").
SERVO_TORQUE = 0.95
#: Webots' default maxVelocity of a servo, rad/s (robots.md F.1); the cable's is this times the horn radius.
SERVO_MAX_VELOCITY = 10.0
#: The ratio of the hind legs' segments to the fore legs' (seed 001, 7.1: "the latter being 20% longer").
HIND_OVER_FORE = 1.2


@dataclass(frozen=True)
class CheetahWorld:
    """The world settings that change the compiled model: spring stiffness (N/m), foot friction and the
    calibration constants of ``CALIBRATION`` (issue 14), each defaulting to the value in ``cheetah.xml``."""

    spring_fore: float = 3000.0
    spring_hind: float = 5000.0
    #: Coulomb friction coefficient of the feet; negative means "infinite" as in the report's Table 2.
    foot_friction: float = 1.0
    #: Mass of the torso box (frame, electronics), kg.
    torso_mass: float = CALIBRATION["torso_mass"].default
    #: Mass of each leg's servo block (its hip and knee servos) at the hip, kg.
    servo_block_mass: float = CALIBRATION["servo_block_mass"].default
    #: Length of each of a fore leg's three segments, m; the hind legs' are HIND_OVER_FORE times as long.
    segment_fore: float = CALIBRATION["segment_fore"].default
    #: Where the spring tendon leaves the thigh: the fraction of the thigh from the hip to the knee.
    spring_attach: float = CALIBRATION["spring_attach"].default
    #: The leg springs' damping, N s/m.
    spring_damping: float = CALIBRATION["spring_damping"].default
    #: Forward offset of the torso box's mass centre from its geometric centre, m.
    com_offset_x: float = CALIBRATION["com_offset_x"].default
    #: Distance between the left and the right hip joints, m.
    track_width: float = CALIBRATION["track_width"].default
    #: Radius of the knee servo's horn, m: the cable pulls with SERVO_TORQUE / r at up to
    #: SERVO_MAX_VELOCITY * r.
    knee_horn_radius: float = CALIBRATION["knee_horn_radius"].default

    @property
    def infinite_friction(self) -> bool:
        return self.foot_friction < 0.0

    def changed(self, key: str) -> bool:
        """Whether calibration constant ``key`` differs from its value in ``cheetah.xml``."""
        return bool(getattr(self, key) != CALIBRATION[key].default)


@dataclass(frozen=True)
class CheetahIndices:
    """Addresses in qpos / ctrl / tendons of one compiled model, in the CPG's leg order."""

    hip_ctrl: tuple[int, ...]
    knee_ctrl: tuple[int, ...]
    hip_qpos: tuple[int, ...]
    knee_qpos: tuple[int, ...]
    spring_tendon: tuple[int, ...]
    foot_geom: tuple[int, ...]
    torso_body: int


def build_spec(world: CheetahWorld) -> mujoco.MjSpec:
    """The Cheetah spec with ``world`` applied (not compiled)."""
    if world.spring_fore <= 0 or world.spring_hind <= 0:
        raise ValueError("spring stiffness must be positive")
    if world.foot_friction == 0.0:
        raise ValueError("foot_friction must be positive, or negative for infinite friction")
    for key, constant in CALIBRATION.items():
        if not constant.allows(getattr(world, key)):
            raise ValueError(f"{key} must lie in [{constant.low}, {constant.high}] {constant.unit}")
    spec = mujoco.MjSpec.from_file(str(model_path("cheetah/cheetah.xml")))
    for leg, fore in zip(LEGS, FORELIMB, strict=True):
        tendon = spec.tendon(f"{leg}_spring")
        tendon.stiffness[0] = world.spring_fore if fore else world.spring_hind
        foot = spec.geom(f"{leg}_foot")
        if world.infinite_friction:
            foot.friction[0] = INFINITE_FRICTION
            foot.solref = list(INFINITE_SOLREF)
        else:
            foot.friction[0] = world.foot_friction
    if world.infinite_friction:
        spec.option.impratio = INFINITE_IMPRATIO
    _apply_calibration(spec, world)
    return spec


def _apply_calibration(spec: mujoco.MjSpec, world: CheetahWorld) -> None:
    """Set the calibration constants of ``world``; those at their defaults leave the file's numbers as they
    are (recomputing them would round differently and change the compiled model's bytes)."""
    # a key at its default leaves the file's number (an edited model file then changes the model, and the
    # digest sees it)
    if world.changed("torso_mass"):
        spec.geom("torso").mass = world.torso_mass
    for leg in LEGS:
        if world.changed("servo_block_mass"):
            spec.geom(f"servos_{leg}").mass = world.servo_block_mass
        if world.changed("spring_damping"):
            spec.tendon(f"{leg}_spring").damping[0] = world.spring_damping
    if world.changed("segment_fore"):
        _scale_legs(spec, world.segment_fore / CALIBRATION["segment_fore"].default)
    if world.changed("spring_attach"):
        for leg in LEGS:  # on the thigh segment, which runs from the hip (0) to the knee (the shank's origin)
            spec.site(f"{leg}_spring_top").pos = world.spring_attach * np.array(spec.body(f"{leg}_shank").pos)
    if world.changed("track_width"):
        _set_track(spec, world.track_width)
    if world.changed("com_offset_x"):
        _offset_torso_mass(spec, world.torso_mass, world.com_offset_x)
    if world.changed("knee_horn_radius"):
        for leg in LEGS:
            cable = spec.actuator(f"{leg}_knee")
            cable.forcerange = [-SERVO_TORQUE / world.knee_horn_radius, 0.0]
            cable.userdata = [SERVO_MAX_VELOCITY * world.knee_horn_radius]


def _scale_legs(spec: mujoco.MjSpec, scale: float) -> None:
    """Every segment ``scale`` times as long (the hind legs stay 1.2 x the fore legs), and everything that
    depends on the legs' lengths moved with them.

    Inside a leg: the shank's, cannon's and foot's body positions, the three segment capsules and the spring's
    two sites (the attachment keeps its fraction of the thigh); the foot pad and the joint axes do not change,
    and the pantograph's equality (ankle = -knee) keeps segment 3 parallel to segment 1 at any length. On the
    torso: the hind hips stay where they are, the fore hips sit lower by three times the difference of the
    segments' vertical extents so that the body still stands level, and the fore servo blocks and the shoulder
    brackets follow them; the torso starts as much higher as the hind legs are longer, so that the feet start
    at the same height above the floor. The cables' reference (the springs' relaxed lengths at qpos0) is taken
    from the compiled model (``compile_model``) and follows by itself.
    """
    old_fore_z = float(spec.body("LF_thigh").pos[2])
    hind_z = float(spec.body("LH_thigh").pos[2])
    hind_drop = -sum(float(spec.body(f"LH_{part}").pos[2]) for part in ("shank", "cannon", "foot"))
    for leg in LEGS:
        for part in ("shank", "cannon", "foot"):
            body = spec.body(f"{leg}_{part}")
            body.pos = scale * np.array(body.pos)
        for part in ("thigh", "shank", "cannon"):
            for geom in spec.body(f"{leg}_{part}").geoms:
                geom.fromto = scale * np.array(geom.fromto)
        for end in ("top", "bottom"):
            site = spec.site(f"{leg}_spring_{end}")
            site.pos = scale * np.array(site.pos)
    new_fore_z = hind_z + scale * (old_fore_z - hind_z)
    for leg in ("LF", "RF"):
        thigh = spec.body(f"{leg}_thigh")
        thigh.pos = [thigh.pos[0], thigh.pos[1], new_fore_z]
        block = spec.geom(f"servos_{leg}")
        block.pos = [block.pos[0], block.pos[1], block.pos[2] + new_fore_z - old_fore_z]
    for side in ("left", "right"):  # from the hind hips' level down to the fore hips'
        bracket = spec.geom(f"bracket_{side}")
        top = float(bracket.pos[2] + bracket.size[2])
        bottom = float(bracket.pos[2] - bracket.size[2]) + new_fore_z - old_fore_z
        bracket.size = [bracket.size[0], bracket.size[1], (top - bottom) / 2]
        bracket.pos = [bracket.pos[0], bracket.pos[1], (top + bottom) / 2]
    torso = spec.body("torso")
    torso.pos = [torso.pos[0], torso.pos[1], torso.pos[2] + (scale - 1.0) * hind_drop]


def _set_track(spec: mujoco.MjSpec, track_width: float) -> None:
    """The hips ``track_width`` apart; each hip's servo block and shoulder bracket keep their lateral offsets
    from it (the blocks sit inboard of the hip, the brackets just inside it)."""
    half = track_width / 2
    old_half = abs(float(spec.body("LF_thigh").pos[1]))
    for leg in LEGS:
        sign = 1.0 if leg[0] == "L" else -1.0
        thigh = spec.body(f"{leg}_thigh")
        thigh.pos = [thigh.pos[0], sign * half, thigh.pos[2]]
        block = spec.geom(f"servos_{leg}")
        block.pos = [block.pos[0], sign * (half - (old_half - abs(float(block.pos[1])))), block.pos[2]]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        bracket = spec.geom(f"bracket_{side}")
        bracket.pos = [
            bracket.pos[0],
            sign * (half - (old_half - abs(float(bracket.pos[1])))),
            bracket.pos[2],
        ]


def _offset_torso_mass(spec: mujoco.MjSpec, torso_mass: float, offset_x: float) -> None:
    """Move the torso box's mass ``offset_x`` forward without moving its collision box: the box keeps its
    shape and contacts but no mass, and a non-colliding, invisible copy of it at the offset carries the mass
    (and so the same inertia about its own centre)."""
    box = spec.geom("torso")
    box.mass = 0.0
    spec.body("torso").add_geom(
        name="torso_mass",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(box.size),
        pos=[float(box.pos[0]) + offset_x, float(box.pos[1]), float(box.pos[2])],
        mass=torso_mass,
        contype=0,
        conaffinity=0,
        group=3,
        rgba=[0.0, 0.0, 0.0, 0.0],
    )


def indices(model: mujoco.MjModel) -> CheetahIndices:
    """The model's addresses, read once per model object (models from ``load_model`` live on)."""
    return _indices(id(model), model)


@functools.lru_cache(maxsize=16)
def _indices(model_id: int, model: mujoco.MjModel) -> CheetahIndices:
    def act(name: str) -> int:
        return int(model.actuator(name).id)

    def qadr(name: str) -> int:
        return int(model.jnt_qposadr[model.joint(name).id])

    return CheetahIndices(
        hip_ctrl=tuple(act(f"{leg}_hip") for leg in LEGS),
        knee_ctrl=tuple(act(f"{leg}_knee") for leg in LEGS),
        hip_qpos=tuple(qadr(f"{leg}_hip") for leg in LEGS),
        knee_qpos=tuple(qadr(f"{leg}_knee") for leg in LEGS),
        spring_tendon=tuple(int(model.tendon(f"{leg}_spring").id) for leg in LEGS),
        foot_geom=tuple(int(model.geom(f"{leg}_foot").id) for leg in LEGS),
        torso_body=int(model.body("torso").id),
    )


def compile_model(world: CheetahWorld) -> mujoco.MjModel:
    """Compile the spec and reference each cable actuator to its spring's relaxed length.

    The cable's command is a compression (0 = relaxed spring, negative = shorter), as the report's plugin
    takes it (section 6.3, Fig. 4); the affine bias term kp * L0 turns it into a target tendon length.
    """
    model = build_spec(world).compile()
    idx = indices(model)
    for act, tendon in zip(idx.knee_ctrl, idx.spring_tendon, strict=True):
        rest = float(model.tendon_lengthspring[tendon, 0])
        model.actuator_biasprm[act, 0] = model.actuator_gainprm[act, 0] * rest
    return model


@functools.lru_cache(maxsize=16)
def load_model(world: CheetahWorld) -> mujoco.MjModel:
    """The compiled model for ``world``, cached per process (DESIGN: models stay loaded in workers).

    Callers must treat the returned model as read-only.
    """
    return compile_model(world)


@functools.lru_cache(maxsize=16)
def _bank(model_id: int, model: mujoco.MjModel) -> ServoBank:
    return ServoBank.from_model(model)


def servo_bank(model: mujoco.MjModel) -> ServoBank:
    """The servo law's limits (workers/servo.py) of every actuator of a compiled Cheetah model, in actuator
    order: four hips, then four cables. Cached per model object (models from ``load_model`` live on)."""
    return _bank(id(model), model)


def spring_compression(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Each leg's spring length minus its relaxed length (m; negative = compressed), in CPG leg order."""
    idx = indices(model)
    tendons = list(idx.spring_tendon)
    return data.ten_length[tendons] - model.tendon_lengthspring[tendons, 0]
