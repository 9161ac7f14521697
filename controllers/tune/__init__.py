"""Closed-loop tuning of V and the controller gains (``lyapopt tune``; docs/math.md sections 2, 4, 5; docs/tune.md).

``space`` (V and gains as one vector), ``starts`` (ring32 and other start sets), ``objective``
(effective times, robust statistic, plant family, realism samples), ``search`` (CMA-ES within a budget),
``report`` (tuned vs P1..P4, the V file, history).
"""

from ..starts import START_SETS as START_SETS
from ..starts import get_starts as get_starts
from ..starts import ring32 as ring32
from .objective import STATISTICS as STATISTICS
from .objective import Evaluation as Evaluation
from .objective import Objective as Objective
from .objective import effective_times as effective_times
from .objective import evaluate as evaluate
from .objective import field_robot as field_robot
from .objective import plant_family as plant_family
from .objective import realism_samples as realism_samples
from .search import TuneOptions as TuneOptions
from .search import TuneResult as TuneResult
from .search import tune as tune
from .space import Configs as Configs
from .space import Space as Space
