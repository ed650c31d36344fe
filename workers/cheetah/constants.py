"""The numbers of ``cheetah.run`` (seed report 001): the swept parameters' bounds and base values, the
tip-over rule, the rollout chunk and the report's Table-3 speeds.

The robot's own dimensions and the world's constants live with the model loader (``model.py``), the CPG's
with the CPG (``cpg.py``).
"""

from __future__ import annotations

#: Base values per gait: the end points of the report's naive experiments (Table 1, sections 7.2-7.5).
#: walk: w3 optimum (omega_stance 3, amplitude 0.9) and the stable offset peak (0.2, -0.2) of Fig. 8;
#: pace: p3 (10, 17, 3.1) with the offsets of p1/p2 (its offset optimum is only shown in Fig. 9c);
#: trot: t3 (10, 23, 1.7), offset optimum (0, 0); bound: b3 (25, 15, 2.1), offset optimum (0, 0).
BASE_PARAMETERS: dict[str, dict[str, float]] = {
    "walk": {
        "omega_swing": 8.0,
        "omega_stance": 3.0,
        "amplitude": 0.9,
        "offset_fore": 0.2,
        "offset_hind": -0.2,
    },
    "pace": {
        "omega_swing": 10.0,
        "omega_stance": 17.0,
        "amplitude": 3.1,
        "offset_fore": 0.37,
        "offset_hind": 0.12,
    },
    "trot": {
        "omega_swing": 10.0,
        "omega_stance": 23.0,
        "amplitude": 1.7,
        "offset_fore": 0.0,
        "offset_hind": 0.0,
    },
    "bound": {
        "omega_swing": 25.0,
        "omega_stance": 15.0,
        "amplitude": 2.1,
        "offset_fore": 0.0,
        "offset_hind": 0.0,
    },
}

#: (low, high, description). The bounds cover every value of Tables 1 and 2 and the ranges of section 7.
BOUNDS: dict[str, tuple[float, float, str]] = {
    "omega_swing": (0.5, 30.0, "omega_swing of Eq. 3, rad/s (the y < 0 half-cycle)"),
    "omega_stance": (0.5, 30.0, "omega_stance of Eq. 3, rad/s (the y > 0 half-cycle)"),
    "amplitude": (0.0, 3.2, "hip amplitude of section 6.3, rad (forelimbs x1.2)"),
    "offset_fore": (-0.8, 0.8, "forelimb hip offset, rad, positive = forward"),
    "offset_hind": (-0.8, 0.8, "hind-limb hip offset, rad, positive = forward"),
}

#: A trial counts as tipped over once the body's up axis leans more than this from the vertical.
TIP_ANGLE_DEG = 60.0
#: Simulated seconds per rollout chunk: the health and deadline checks run between chunks. Two chunks per 25 s
#: trial (each about 0.12 s of CPU on the 2-core reference machine, so a deadline is seen within a fraction
#: of a second); the chunks carry the warm start, so their length cannot change a trajectory (tests), only
#: the Python work between them (ten 2.5 s chunks cost about 0.3 % of a trial, issue 17).
CHUNK_S = 12.5

#: The speeds of the report's Table 3 (section 8.6), m/s: the task's default ``table_thresholds``.
TABLE3_THRESHOLDS: tuple[float, ...] = (0.09, 0.12, 0.15, 0.18)
