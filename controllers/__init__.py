"""Control laws and the closed-loop simulator (MATH.md sections 2, 5 and 6)."""

import lyapopt  # noqa: F401  (float64)

from .laws import AicardiGains as AicardiGains
from .laws import AstolfiGains as AstolfiGains
from .laws import GradientGains as GradientGains
from .presets import PRESETS as PRESETS
from .presets import get_preset as get_preset
from .robot import Limits as Limits
from .simulator import Realism as Realism
from .simulator import Settings as Settings
from .simulator import simulate as simulate
