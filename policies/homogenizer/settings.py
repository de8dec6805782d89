"""Settings of the GP search (no heavy imports: the command line reads the defaults from here)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SearchSettings:
    """GP and termination settings; the defaults suit the built-in problems."""

    population: int = 100
    max_generations: int = 100
    target_cost: float = 1e-4
    """Mean cost below which the search stops (exact transformations sit near 1e-6)."""
    patience: int = 10
    """Generations without a better fitness before a restart (or the stop, once restarts run out)."""
    restarts: int = 3
    """Fresh populations tried after stagnation before giving up."""
    time_budget_s: float = 300.0
    cx_prob: float = 0.6
    mut_prob: float = 0.4
    tournament_size: int = 3
    elite: int = 4
    init_max_depth: int = 3
    max_height: int = 6
    size_penalty: float = 1e-4
    time_weight: float = 1.0

    def __post_init__(self) -> None:
        if self.population < 4 or self.elite < 1 or self.elite >= self.population:
            raise ValueError("population must be >= 4 and 1 <= elite < population")
        if self.max_generations < 1 or self.patience < 1 or self.tournament_size < 2:
            raise ValueError("max_generations, patience >= 1 and tournament_size >= 2 required")
        if self.restarts < 0:
            raise ValueError("restarts must be >= 0")
        if not (0.0 <= self.cx_prob <= 1.0 and 0.0 <= self.mut_prob <= 1.0):
            raise ValueError("cx_prob and mut_prob must lie in [0, 1]")
        if self.time_budget_s <= 0.0 or self.target_cost < 0.0 or self.size_penalty < 0.0:
            raise ValueError("time_budget_s > 0, target_cost >= 0 and size_penalty >= 0 required")
