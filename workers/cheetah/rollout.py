"""One ``cheetah.run`` rollout: the whole open-loop control sequence run in C (``mujoco.rollout``) in chunks,
with a health check and a deadline check after each one, and the stored states played back to an observer.

A trial costs little beside its physics (issue 17: at most 1.03x the same controls replayed through one
``mujoco.rollout`` call), so what a trial would otherwise redo is kept per model: the initial state and the
actuators' initial positions (read-only), and one scratch ``MjData`` per model and thread, reset to the state
a fresh one has before each trial (a new ``MjData`` and its first-touch page faults cost 0.2-0.5 % of a
trial).
"""

from __future__ import annotations

import functools
import threading
import time

import mujoco
import numpy as np
from mujoco import rollout

from workers.cheetah.constants import CHUNK_S
from workers.cheetah.model import indices
from workers.physics import check_health
from workers.tasks.base import FrameClock, TrialTimeoutError

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: Models whose scratch data a thread keeps (as many as ``load_model`` caches).
_SCRATCH_MODELS = 16


@functools.lru_cache(maxsize=2 * _SCRATCH_MODELS)
def _scratch(thread: int, model_id: int, model: mujoco.MjModel) -> mujoco.MjData:
    """The scratch data of a thread (its ident: a thread that reuses a finished one's ident gets its data,
    which nobody else uses then) for a model (its id, the model kept alive in the key so the id stays its)."""
    del thread, model_id
    return mujoco.MjData(model)


def scratch_data(model: mujoco.MjModel) -> mujoco.MjData:
    """This thread's scratch data for ``model``, reset (``mj_resetData``: as ``MjData(model)`` holds it)."""
    data = _scratch(threading.get_ident(), id(model), model)
    mujoco.mj_resetData(model, data)
    return data


@functools.lru_cache(maxsize=_SCRATCH_MODELS)
def _initial(model_id: int, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    del model_id  # the key: models from ``load_model`` live on, and a model is read-only to its users
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, state, _STATE)
    mujoco.mj_forward(model, data)
    idx = indices(model)
    start = np.zeros(model.nu)
    start[list(idx.hip_ctrl)] = data.qpos[list(idx.hip_qpos)]
    tendons = list(idx.spring_tendon)
    start[list(idx.knee_ctrl)] = data.ten_length[tendons] - model.tendon_lengthspring[tendons, 0]
    state.setflags(write=False)
    start.setflags(write=False)
    return state, start


def _initial_of(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(initial full-physics state, actuators' initial positions) of ``model``: read-only, once per model."""
    return _initial(id(model), model)


def initial_positions(model: mujoco.MjModel) -> np.ndarray:
    """Each actuator's position in its control's coordinates at the initial state: the hip angles and the
    springs' compressions (the cable's control is a compression, 0 = relaxed). A copy of the per-model
    value."""
    return _initial_of(model)[1].copy()


def open_loop(model: mujoco.MjModel, controls: np.ndarray, deadline: float | None) -> np.ndarray:
    """Run the whole open-loop sequence from the model's initial state; return the state after every step.

    Chunks carry MuJoCo's solver warm start, so the result equals one uninterrupted rollout bit for bit.
    ``mujoco.rollout`` clears the warning counters at the start of every call and stops stepping at the first
    warning, so the health check after a chunk counts from zero. The check reads the chunk's last state (the
    data's) and the counters only: the state (time, qpos, qvel) is finite at every earlier step of the chunk,
    since MuJoCo's own checks at the start of the next step warn (BADQPOS, BADQVEL) on any non-finite or huge
    qpos or qvel, and that warning fails the check.
    """
    data = scratch_data(model)
    state = _initial_of(model)[0]
    warmstart = np.zeros((1, model.nv))
    n_total = controls.shape[0]
    states = np.empty((n_total, state.size))
    chunk = max(1, round(CHUNK_S / model.opt.timestep))
    for start in range(0, n_total, chunk):
        stop = min(n_total, start + chunk)
        rollout.rollout(
            model,
            data,
            state,
            controls[None, start:stop],
            initial_warmstart=warmstart,
            state=states[None, start:stop],
        )
        check_health(data)
        state = states[stop - 1]
        warmstart[0] = data.qacc_warmstart
        if deadline is not None and time.monotonic() > deadline:
            raise TrialTimeoutError(
                f"ran past the deadline at t={data.time:.3f} s of {n_total * model.opt.timestep} s"
            )
    return states


def play(model: mujoco.MjModel, states: np.ndarray, clock: FrameClock) -> None:
    """Show the initial state, then the stored states at the clock's frame times, on a data of its own."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    clock(model, data)
    for state in states:
        if state[0] + 1e-9 < clock.next_time:  # only the states that become frames are loaded
            continue
        mujoco.mj_setState(model, data, state, _STATE)
        mujoco.mj_forward(model, data)
        clock(model, data)


def initial_state(model: mujoco.MjModel) -> np.ndarray:
    """The model's initial full-physics state (a copy of the per-model value)."""
    return _initial_of(model)[0].copy()
