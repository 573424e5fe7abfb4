"""The parameter table: every parameter exolog knows, once (:mod:`exolog.model.table`).

The ground floor of the package: it imports only the standard library. Everything
that holds, checks or documents a parameter is built from this table or checked
against it (``tests/test_parameter_table.py``).
"""

from __future__ import annotations

from .range import Range, first_outside, outside
from .table import (ALIAS_PLACES, BY_NAME, CONTAINERS, CONTROLLER_SETTING, DEVICE_PHYSICS,
                    DEVICE_SETTING, KINDS, PARAMETERS, SESSION_FACT, SESSION_TOTAL, Alias, Fit,
                    Parameter, alias_warning, by_name, controller_settings, device_doc, file_aliases, fit_table,
                    ranges, rows, uncertainty_keys)

__all__ = [
    "ALIAS_PLACES", "BY_NAME", "CONTAINERS", "CONTROLLER_SETTING", "DEVICE_PHYSICS",
    "DEVICE_SETTING", "KINDS", "PARAMETERS", "SESSION_FACT", "SESSION_TOTAL", "Alias", "Fit",
    "Parameter", "Range", "alias_warning", "by_name", "controller_settings", "device_doc", "file_aliases",
    "first_outside", "fit_table", "outside", "ranges", "rows", "uncertainty_keys",
]
