"""The one place that reads mcap-ros2-support's private internals, for the fast CDR path.

exolog decodes a ROS 2 topic's messages by layout (:mod:`exolog.io.ros2`): a tracing
reader records where each number of one message lies. That tracing needs three
names mcap-ros2-support does not publish: its ``CdrReader`` class and, in
``_dynamic``, the message-definition walker and the complex-type reader. They are
imported here and nowhere else. When a release renames or changes them,
:func:`layout_internals` returns ``None`` with the reason, the decoder falls back
to the public decoder message by message (about 20k messages/s instead of
millions), and the log carries a warning that says so: never silently.
``tests/test_sources.py`` fails on a release where the internals are gone, so an
upgrade that loses the fast path is seen in CI before a user sees it.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Any, Callable

__all__ = ["LayoutInternals", "layout_internals", "package_version"]


@dataclass(frozen=True)
class LayoutInternals:
    """What the layout tracing uses of mcap-ros2-support."""

    cdr_reader: type
    time_definition: Any
    for_each_msgdef: Callable[..., None]
    read_complex_type: Callable[..., Any]


def package_version() -> str:
    """mcap-ros2-support's installed version, or ``"unknown"``."""
    try:
        return metadata.version("mcap-ros2-support")
    except metadata.PackageNotFoundError:
        return "unknown"


def layout_internals() -> tuple[LayoutInternals | None, str]:
    """The internals, or ``None`` and why they cannot be had."""
    try:
        from mcap_ros2._cdr import CdrReader  # lazy: ros2 extra
        from mcap_ros2._dynamic import (  # lazy: ros2 extra
            TimeDefinition, _for_each_msgdef, _read_complex_type)
    except ImportError as exc:
        return None, f"mcap-ros2-support {package_version()} lacks {exc.name or exc}"
    for name in ("_unpack", "_align", "sequence_length"):  # what the tracer overrides
        if not hasattr(CdrReader, name):
            return None, f"mcap-ros2-support {package_version()}'s CdrReader has no {name}"
    return LayoutInternals(CdrReader, TimeDefinition, _for_each_msgdef, _read_complex_type), ""
