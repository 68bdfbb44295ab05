"""The simulated child (a Gymnasium environment)."""

from app.sim.child import PROFILES, ChildDynamics, ChildEnv, ChildProfile, get_profile

__all__ = ["PROFILES", "ChildDynamics", "ChildEnv", "ChildProfile", "get_profile"]
