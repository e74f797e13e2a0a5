"""The ``explore`` stage: the refinement restarted from the other functional starts."""

from __future__ import annotations

from typing import TYPE_CHECKING

from kinid.identify.start.explore import explore

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["ExploreStage"]


class ExploreStage:
    """Restarts of the refinement for tracked pairs with several hinges; the lowest cost wins.

    Runs after ``refine`` when the refinement ran and ``config.explore`` is on
    (:func:`kinid.identify.start.explore.explore`); sets the run's ``exploration``.
    """

    name = "explore"
    rerun_on_resume = False

    def run(self, run: IdentifyRun) -> None:
        """Set ``run.exploration`` (None when there was nothing to explore)."""
        if not run.config.refine or not run.config.explore or run.refinement is None:
            return
        run.exploration = explore(run)
