"""Moved to :mod:`twin.interfaces.gym`; this alias keeps ``import twin.gym`` (which registers
``ddh-twin/Track-v0`` and ``ddh-twin/Boom-v0`` with Gymnasium) working for existing code."""

from twin.interfaces.gym import IDS, DDHEnv, register

__all__ = ["IDS", "DDHEnv", "register"]
