"""What runs on a worker: the trial contract, the task registry, controllers and MuJoCo helpers.

This package imports numpy and mujoco only; it never imports ``campaign`` or a database library, so a Ray
worker needs nothing else.
"""
