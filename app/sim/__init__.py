"""The simulated child (a Gymnasium environment)."""

from app.sim.child import (
    DYNAMICS,
    PROFILES,
    ChildDynamics,
    ChildEnv,
    ChildProfile,
    ProfileChange,
    ThresholdDrift,
    get_dynamics,
    get_profile,
)

__all__ = [
    "DYNAMICS",
    "PROFILES",
    "ChildDynamics",
    "ChildEnv",
    "ChildProfile",
    "ProfileChange",
    "ThresholdDrift",
    "get_dynamics",
    "get_profile",
]
