"""A J_X problem: system, domain X, input set U, exponent q and quadrature rule together."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from .candidates import Family, Params
from .domain import PUBLISHED_DOMAIN, Box
from .errors import InputError
from .functional import Estimate, admissibility_batch
from .inputs import InputSet, Unbounded
from .quadrature import GaussLegendre, Rule
from .systems import UNICYCLE, ControlAffineSystem


@dataclass(frozen=True)
class Problem:
    """Everything J_X[V] depends on besides V (docs/math.md section 3). Defaults: the published setting."""

    system: ControlAffineSystem = UNICYCLE
    domain: Box = PUBLISHED_DOMAIN
    inputs: InputSet = field(default_factory=Unbounded)
    q: float = 2.0
    rule: Rule = GaussLegendre(64)
    dtype: Any = None

    def score(
        self, family: Family, params: Params, *, progress: bool | None = None, desc: str = "J_X"
    ) -> Estimate:
        """J and its error for a batch of candidates of one family (params with a leading axis)."""
        if family.n != self.system.n:
            raise InputError(
                f"family {family.name} is for n = {family.n} states, "
                f"system {self.system.name} has {self.system.n}"
            )
        count = int(np.shape(next(iter(params.values())))[0]) if params else 1
        bar = tqdm(total=count, desc=desc, unit="cand", delay=1.0, disable=progress is False or None)
        update: Callable[[int], None] = bar.update
        try:
            return admissibility_batch(
                family.V,
                params,
                self.system,
                self.domain,
                rule=self.rule,
                inputs=self.inputs,
                q=self.q,
                dtype=self.dtype,
                progress=update,
            )
        finally:
            bar.close()

    def to_json(self) -> dict:
        return {
            "system": self.system.name,
            "domain": self.domain.as_lists(),
            "U": self.inputs.to_json(),
            "q": self.q,
            "rule": self.rule.describe(),
        }
