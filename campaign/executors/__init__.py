"""Executors run trials: ``base`` holds the contract, ``registry`` the kinds by name (see its docstring)."""

from campaign.executors.registry import (
    ExecutorSettings,
    UnknownExecutorError,
    executor_kinds,
    get_executor,
    make_executor,
    needs_store,
    register,
)

__all__ = [
    "ExecutorSettings",
    "UnknownExecutorError",
    "executor_kinds",
    "get_executor",
    "make_executor",
    "needs_store",
    "register",
]
