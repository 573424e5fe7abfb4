"""Energy of each actuator over a session: ``exolog energy``.

Each module holds one idea, and its docstring the method:

:mod:`.air`
    The muscles' air: each muscle's pressure estimated from its noisy sensor (the
    command-model filter, or the measurement-only one), the air its rises draw, the
    angle its contraction is read from.
:mod:`.motor`
    The motor's battery energy, measured (``/exo/power``) and modelled from torque
    and speed, where it goes (mechanical work, copper, drive, braking), its heat.
:mod:`.phases`
    Lift, hold, lower and rest from the motion, and the task cycles.
:mod:`.tank`
    The tank check: the logged tank pressure's drop against the muscles' air.
:mod:`.session`
    The session's energy: the parts put together per tick (with the valves and the
    board), summed over the session, its phases and its cycles
    (:func:`session_energy`, :class:`EnergyReport`).
:mod:`.text`
    The text ``exolog energy`` prints (:func:`format_energy`).

Every public name of those modules is importable from here as well.
"""

from __future__ import annotations

# Each module's public names, as python-control's package does it.
from . import air, motor, phases, session, tank, text
from .air import *  # noqa: F403
from .motor import *  # noqa: F403
from .phases import *  # noqa: F403
from .session import *  # noqa: F403
from .tank import *  # noqa: F403
from .text import *  # noqa: F403

__all__ = [*air.__all__, *motor.__all__, *phases.__all__, *tank.__all__, *session.__all__,
           *text.__all__]
