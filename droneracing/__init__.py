"""droneracing: quadrotor racing with deep reinforcement learning and time-optimal planners."""

from droneracing.core.dynamics import QuadParams, QuadState, SimConfig, paper_quad
from droneracing.core.env import EnvConfig, EnvParams, EnvState, make_env, make_params
from droneracing.core.track import Track, get_track, load_track
from droneracing.core.version import __version__

__all__ = ["EnvConfig", "EnvParams", "EnvState", "QuadParams", "QuadState", "SimConfig", "Track",
           "get_track", "load_track", "make_env", "make_params", "paper_quad", "__version__"]
