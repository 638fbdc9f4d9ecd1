"""``NAME=VALUE`` command-line overrides of a frozen config dataclass (``--set`` for
``ControllerConfig``, ``--planner-set`` for ``PlannerConfig``): typed from each field's default,
checked by constructing the config, refused with a clear message."""

from __future__ import annotations

from dataclasses import fields

_TRUE = ("1", "true", "yes", "on")


def parse_config_overrides(cls, items: list[str], flag: str, exclude: tuple[str, ...] = ()) -> dict:
    """``items`` (``name=value``) into a dict of ``cls`` field values: the type of the field's
    default (bool from 1/true/yes/on, int, float, str), ``none`` for None. Only fields with a
    scalar or None default, minus ``exclude``, can be set. An unknown name, a value of the wrong
    type or one the config refuses raises ``SystemExit`` naming ``flag``."""
    defaults = cls()
    names = {f.name for f in fields(cls)
             if isinstance(getattr(defaults, f.name), (bool, int, float, str)) or getattr(defaults, f.name) is None}
    names -= set(exclude)
    out: dict = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in names:
            raise SystemExit(f"{flag}: unknown {cls.__name__} field in {item!r}; expected NAME=VALUE with NAME one of "
                             f"{sorted(names)}")
        d = getattr(defaults, name)
        try:
            if value.lower() == "none":
                out[name] = None
            elif isinstance(d, bool):
                out[name] = value.lower() in _TRUE
            elif isinstance(d, (int, float, str)):
                out[name] = type(d)(value)
            else:  # a None default: a number
                out[name] = float(value)
        except ValueError as exc:
            raise SystemExit(f"{flag}: {name}={value!r}: {exc}") from exc
    try:
        cls(**out)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"{flag}: {exc}") from exc
    return out
