"""The report's overall progress bar: one tick per finished study."""

from __future__ import annotations

__all__ = ["stages", "tick"]


def stages(progress: bool, total: int, desc: str):
    """The overall progress bar of a report (None without progress)."""
    if not progress:
        return None
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, unit="study", position=0)


def tick(bar, what: str) -> None:
    """Advance the overall progress bar (if any) past a finished study."""
    if bar is not None:
        bar.set_postfix_str(what, refresh=False)
        bar.update(1)
