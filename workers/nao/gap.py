"""The reality-gap world of ``nao.beacon_walk``: a "real" robot and field that differ from the training world.

Seed 000 fine-tunes the simulated best gait on the real Nao on a carpet, without a supervisor. Where there is no
robot, this world stands in for it (a proxy): every trial runs on a model that differs from the training model
in the ways a real Nao and a real field do, and falls cost the robot's own get-up time (``getup_time_s``).

World settings (``[task.world]`` of a campaign file). Each *nominal* setting moves the whole world; each
*spread* setting makes a per-trial perturbation, drawn from the trial's seed (below). Every default is the
training world, and a world at its defaults is not edited at all (bit-for-bit the model of models/nao/nao.xml).

===========================  =========  ==============================================================
setting                      default    what it does
===========================  =========  ==============================================================
``floor_friction``           1.0        sliding friction of the floor
``foot_friction``            1.0        factor on it for the robot's contacts (sole material)
``friction_spread``          0.0        per trial: friction x U(1 - s, 1 + s)
``floor_timeconst_s``        0.02       floor contact solref[0] (s): larger = softer (a carpet)
``floor_dampratio``          1.0        floor contact solref[1]
``floor_solimp_dmin``        0.9        floor solimp[0]: impedance at zero penetration (lower = softer)
``floor_solimp_dmax``        0.95       floor solimp[1]: impedance at ``floor_solimp_width`` and beyond
``floor_solimp_width``       0.001      floor solimp[2] (m): penetration over which dmin -> dmax
``floor_softness_spread``    0.0        per trial: floor_timeconst_s x U(1 - s, 1 + s)
``mass_spread``              0.0        per trial and body: mass and inertia x U(1 - s, 1 + s)
``com_offset_m``             0.0        per trial and body: CoM moved by U(-c, c) on each axis (m)
``motor_strength``           1.0        torque limit (forcerange) of every leg motor x this
``motor_gain``               1.0        position gain kp of every leg motor x this
``motor_spread``             0.0        per trial and motor: forcerange and kp x U(1 - s, 1 + s)
``latency_steps``            0          joint targets reach the motors this many 10 ms motion steps late
``latency_spread_steps``     0          per trial: latency_steps + a uniform integer in [0, spread]
``perception_bearing_bias``  0.0        per trial: a constant camera bearing error U(-b, b) (rad)
``perception_bearing_noise`` 0.0        extra per-sighting bearing noise, Gaussian (rad), on top of the
                                        task option ``bearing_noise`` (the two add in quadrature)
``perception_distance_noise`` 0.0       the same for the relative distance noise (``distance_noise``)
``perception_dropout``       0.0        probability that a visible beacon is not detected in a frame
``getup_yaw_noise``          0.0        heading error (Gaussian, rad) of the robot's own get-up
``getup_time_s``             0.0        (task.py) 0: the supervisor; > 0: the get-up time of a fall
===========================  =========  ==============================================================

Contacts. MuJoCo combines two geoms' friction by the maximum and averages their solref/solimp, so on its own
a floor friction below the soles' 1.0 does nothing and a soft floor is half as soft as asked. Whenever a floor
setting is not at its default the floor geom gets ``priority = 1``: every contact with the floor then uses the
floor's values, friction = ``floor_friction x foot_friction x draw`` and the floor's solref/solimp. (The soles
are the only robot geoms on the floor while the robot walks, so "foot friction" is a factor of the floor's.)

Draws. ``draw(world, seed)`` takes its uniforms from ``numpy.random.default_rng([seed, GAP_STREAM])`` (a
stream of its own: the task's perception noise and start heading, drawn from ``random.Random(seed)``, are
unchanged) in a fixed order, all of them whatever is enabled, so that turning one perturbation on never
changes another's draw: friction, floor softness, per-body mass (body order of the model), per-body CoM (x, y,
z per body), per-motor strength, latency, bearing bias, then the seed of the in-trial generator (perception
dropout, extra perception noise, get-up heading). Same seed, same world: same model, bit for bit.

Applying. The perturbation is applied to a copy of the parsed ``mujoco.MjSpec`` (edit the spec, compile):
compiling recomputes everything a mass change implies (subtree masses, inverse weights, ...), and a compile of
this model takes about 1.3 ms, which is nothing next to a trial (0.2 - 2 s). Compiled models are cached per
(world settings, perturbation) in a small LRU: a world without spreads compiles once per process, a world
with spreads once per trial (a replay or repeated trial of the same seed reuses it). Latency, perception and
get-up are not model properties; the trial applies them (task.py).
"""

from __future__ import annotations

import math
import random
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from models import model_path
from workers.tasks.base import Sighting if False else None  # noqa: F401  (placeholder, replaced below)
