"""Which topics the recorder records (no rclpy import)."""

from __future__ import annotations

import re
from dataclasses import dataclass


def is_hidden(topic: str) -> bool:
    """A ROS hidden topic: one of its name parts starts with ``_`` (e.g. ``/a/_action/x``)."""
    return any(part.startswith("_") for part in topic.split("/"))


@dataclass(frozen=True)
class TopicFilter:
    """``include`` / ``exclude`` regexes (``re.search``; empty: no constraint) and hidden
    topics (skipped unless ``include_hidden``)."""

    include: str = ""
    exclude: str = ""
    include_hidden: bool = False

    def __post_init__(self):
        for name in ("include", "exclude"):
            try:
                re.compile(getattr(self, name))
            except re.error as exc:
                raise ValueError(f"bad {name} regex {getattr(self, name)!r}: {exc}") from exc

    def __call__(self, topic: str) -> bool:
        if is_hidden(topic) and not self.include_hidden:
            return False
        if self.include and not re.search(self.include, topic):
            return False
        return not (self.exclude and re.search(self.exclude, topic))
