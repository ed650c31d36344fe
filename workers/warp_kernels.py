"""The batched rollout's own Warp kernels (``workers.warp_backend`` imports this module only when it runs a
batch, so that nothing else imports Warp).

No ``from __future__ import annotations`` here: Warp reads a kernel's argument types from its annotations,
which must be objects, not strings.
"""

import warp as wp


@wp.kernel
def set_ctrl(
    controls: wp.array3d(dtype=wp.float32),  # type: ignore[valid-type]
    k: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
    ctrl: wp.array2d(dtype=wp.float32),  # type: ignore[valid-type]
):
    """Step ``k[0]`` of the chunk's controls into every world's ``ctrl``."""
    w, j = wp.tid()  # type: ignore[misc]
    ctrl[w, j] = controls[w, k[0], j]


@wp.kernel
def record(
    qpos: wp.array2d(dtype=wp.float32),  # type: ignore[valid-type]
    k: wp.array(dtype=wp.int32),  # type: ignore[valid-type]
    rows: wp.array3d(dtype=wp.float32),  # type: ignore[valid-type]
):
    """Every world's first ``rows.shape[2]`` qpos columns into row ``k[0]`` of the chunk's record."""
    w, c = wp.tid()  # type: ignore[misc]
    rows[k[0], w, c] = qpos[w, c]


@wp.kernel
def advance(k: wp.array(dtype=wp.int32)):  # type: ignore[valid-type]
    """The step counter, on the device so that a captured CUDA graph replays the steps."""
    k[0] = k[0] + 1
