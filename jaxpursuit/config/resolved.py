"""The loaded config: the schema's frozen values and what they resolve to, computed once."""

from __future__ import annotations

import functools
from dataclasses import dataclass

from jaxpursuit.config import curriculum
from jaxpursuit.config.curriculum import StageSpec
from jaxpursuit.config.schema import ConfigSchema


@dataclass(frozen=True)
class Config(ConfigSchema):
    """One run's typed config, as `config.load` returns it: frozen all the way down. Its resolved parts are
    computed by the validation in `config.load` and kept, so that the layers below read them as data
    instead of asking the config layer again."""

    @functools.cached_property
    def stages(self) -> tuple[StageSpec, ...]:
        """The stages this run trains, in order (Table 1's values, budgets, self-play, criteria)."""
        return tuple(curriculum.specs(self))

    @functools.cached_property
    def previous_stage(self) -> str | None:
        """The stage a run that starts later in the curriculum continues from (curriculum.init_from), else None."""
        return curriculum.previous_stage(self.stage, self.curriculum)
