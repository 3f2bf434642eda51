"""droneracing: quadrotor racing with deep reinforcement learning and time-optimal planners."""

from droneracing.dynamics import QuadParams, QuadState, SimConfig, paper_quad
from droneracing.env import EnvConfig, EnvParams, EnvState, make_env, make_params
from droneracing.track import Track, get_track, load_track

__version__ = "0.1.0"

__all__ = ["EnvConfig", "EnvParams", "EnvState", "QuadParams", "QuadState", "SimConfig", "Track",
           "get_track", "load_track", "make_env", "make_params", "paper_quad", "__version__"]
