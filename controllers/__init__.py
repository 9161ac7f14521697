"""Control laws, robot profiles and the closed-loop simulator (docs/math.md sections 2, 5 and 6,
docs/robot-profile.md)."""

from .laws import AicardiGains as AicardiGains
from .laws import AstolfiGains as AstolfiGains
from .laws import GradientGains as GradientGains
from .presets import PRESETS as PRESETS
from .presets import get_preset as get_preset
from .profiles import BURGER as BURGER
from .profiles import BURGER_INSTANT as BURGER_INSTANT
from .profiles import IDEAL as IDEAL
from .profiles import PoseModel as PoseModel
from .profiles import RobotProfile as RobotProfile
from .profiles import get_profile as get_profile
from .simulator import Settings as Settings
from .simulator import simulate as simulate
