"""The plant file (``--plant plant.toml``): calibrated plant parameter values, format v1.

A plant file is TOML (docs/plant-file.md)::

    # comment lines: which logs, when, the twin's version
    format = "twin plant v1"

    [plant]
    payload_mass = 0.9031  # payload at the payload body [kg]
    friction_coulomb = 0.52  # shoulder Coulomb friction [N m]

    [calibration.payload_mass]
    std = 0.0021

``[plant]`` holds plant parameters of :data:`twin.scenarios.parameters.PARAMETERS` (group
``plant``), each judged by :func:`twin.scenarios.parameters.check` like ``--set``; the
optional ``[calibration.NAME]`` tables carry each fitted parameter's standard deviation
(``std``, a number, or the text ``"not identifiable"``) and are informational only.
:func:`write_plant` writes floats with ``repr``, so :func:`read_plant` gives them back bit
for bit.  No third-party TOML writer is needed: the text is written here.  The file's names
and messages are the run parameters' (a ``q0`` in ``[plant]`` is "an initial state"), so it
lives beside them in ``twin.scenarios`` (``twin.plant`` is the arm alone).
"""

from __future__ import annotations

import math
import numbers
import tomllib
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from twin.fileio import atomic_write
from twin.plant.config import PlantConfig, per_part
from twin.scenarios.parameters import INTEGER, PARAMETERS, check, is_ctrl, parts

FORMAT = "twin plant v1"
#: The text of a standard deviation that the calibration could not determine.
NOT_IDENTIFIABLE = "not identifiable"
#: Top-level keys of a plant file (``format`` and ``plant`` required).
TOP_KEYS = ("format", "plant", "calibration")
#: Keys of a ``[calibration.NAME]`` table.
CALIBRATION_KEYS = ("std",)
_GROUP_WORDS = {
    "state": "an initial state",
    "seed": "the seed",
    "fault": "a fault parameter",
}


def plant_names() -> list[str]:
    """The plant parameters, in :data:`PARAMETERS` order (read each time: never a copy)."""
    return [n for n, (group, *_) in PARAMETERS.items() if group == "plant"]


def _bare(name: str, err: ValueError) -> str:
    """``check``'s message without its ``parameter NAME`` prefix."""
    text = str(err)
    for prefix in (f"parameter {name}: ", f"parameter {name} "):
        if text.startswith(prefix):
            return text[len(prefix) :]
    return text


def plant_value(name: str, value: Any) -> float | int:
    """One plant parameter's value, checked: an int for :data:`INTEGER`, else a float.

    Args:
        name: A plant parameter of :data:`PARAMETERS`.
        value: The value (a TOML integer for an integer parameter; any number else).

    Raises:
        ValueError: Not a plant parameter, not a number (a bool is not), not an integer
            where one is needed, not finite, or outside its domain (the message names no
            file: the callers add it).
    """
    if is_ctrl(name):
        raise ValueError("a controller keyword, not a plant parameter (give it with --set)")
    if per_part(name):  # link<i>.mass_scale, <joint>.friction_coulomb: any arm's parts
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"must be a number, got {value!r}")
        try:
            check(name, float(value))
        except ValueError as err:
            raise ValueError(_bare(name, err)) from None
        return float(value)
    if name not in PARAMETERS:
        raise ValueError(f"unknown plant parameter; allowed: {', '.join(plant_names())}")
    group = PARAMETERS[name][0]
    if group != "plant":
        raise ValueError(f"{_GROUP_WORDS.get(group, group)}, not a plant parameter (use --set)")
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        value = int(value)  # numpy integers from a caller of write_plant
    elif isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = float(value)
    else:  # a text, a bool (an int in Python), a table, ...
        raise ValueError(f"must be a number, got {value!r}")
    if name in INTEGER and not isinstance(value, int):
        raise ValueError(f"must be an integer (no decimal point), got {value!r}")
    try:
        check(name, value)  # the value as written (an error says "got -1", not "got -1.0")
    except ValueError as err:
        raise ValueError(_bare(name, err)) from None
    return value if name in INTEGER else float(value)


def plant_values(
    items: Iterable[tuple[str, Any]], prefix: str, together: str
) -> dict[str, float | int]:
    """Plant values checked one by one (:func:`plant_value`), then together by ``PlantConfig``.

    The one validation of a plant file's values, read or written.

    Args:
        items: (name, value) pairs, in order (the first bad one is named).
        prefix: The start of a bad value's message, ``PREFIX NAME: why``.
        together: The start of the message when ``PlantConfig`` refuses the values together.

    Raises:
        ValueError: One line, as above.
    """
    out: dict[str, float | int] = {}
    for name, value in items:
        try:
            out[name] = plant_value(name, value)
        except ValueError as err:
            raise ValueError(f"{prefix} {name}: {err}") from None
    try:
        PlantConfig(**{k: v for k, v in out.items() if not per_part(k)}, **parts(out))
    except ValueError as err:
        raise ValueError(f"{together}: {err}") from None
    return out


def _plant_items(table: Mapping[str, Any], where: str) -> Iterator[tuple[str, Any]]:
    """The ``[plant]`` table's (name, value) pairs; a sub-table is ``ctrl.NAME`` or refused."""
    for key, value in table.items():
        if isinstance(value, dict) and key != "ctrl":  # link3.mass_scale = 1.2 unquoted
            for sub, inner in value.items():
                if not per_part(f"{key}.{sub}"):
                    raise ValueError(f"{where}: [plant] {key}: a table, expected a number")
                yield f"{key}.{sub}", inner
            continue
        if isinstance(value, dict):  # ctrl.kp = 1 is a sub-table in TOML
            key = f"{key}.{next(iter(value), '')}"
        yield key, value


def _calibration_table(
    table: Any, plant: Mapping[str, Any], where: str
) -> dict[str, dict[str, float | None]]:
    """The ``[calibration]`` tables: NAME -> {"std": float or None (not identifiable)}."""
    if not isinstance(table, dict):
        raise ValueError(f"{where}: calibration must be a table ([calibration.NAME])")
    out: dict[str, dict[str, float | None]] = {}
    for name, entry in table.items():
        at = f"{where}: [calibration.{name}]"
        if name not in plant:
            raise ValueError(f"{at}: not a parameter of the file's [plant] table")
        if not isinstance(entry, dict):
            raise ValueError(f"{at}: must be a table (std = ...), got {entry!r}")
        for key in entry:
            if key not in CALIBRATION_KEYS:
                raise ValueError(f"{at} {key}: unknown key; allowed: {', '.join(CALIBRATION_KEYS)}")
        std = entry.get("std", NOT_IDENTIFIABLE)
        if std == NOT_IDENTIFIABLE:
            out[name] = {"std": None}
            continue
        ok = isinstance(std, int | float) and not isinstance(std, bool)
        if not (ok and math.isfinite(std) and std >= 0):
            raise ValueError(
                f"{at} std: must be a finite number >= 0 or {NOT_IDENTIFIABLE!r}, got {std!r}"
            )
        out[name] = {"std": float(std)}
    return out


def _load(path: Path | str) -> tuple[dict[str, Any], str]:
    """The file's TOML data and its name for messages."""
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"{where}: cannot read: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not TOML: not UTF-8 text") from None
    try:
        return tomllib.loads(text), where
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{where}: not TOML: {err}") from None


def read_plant_file(
    path: Path | str,
) -> tuple[dict[str, float | int], dict[str, dict[str, float | None]]]:
    """A plant file's values and its calibration tables (see :func:`read_plant`).

    Returns:
        (values, calibration): parameter name -> value as in :func:`read_plant`; name ->
        ``{"std": float or None}`` (None: not identifiable) for each ``[calibration.NAME]``.

    Raises:
        ValueError: As :func:`read_plant`.
    """
    data, where = _load(path)
    for key in data:
        if key not in TOP_KEYS:
            kind = "table" if isinstance(data[key], dict) else "key"
            raise ValueError(f"{where}: unknown {kind} {key!r}; allowed: {', '.join(TOP_KEYS)}")
    if "format" not in data:
        raise ValueError(f'{where}: no format = "{FORMAT}" line (is it a plant file?)')
    if data["format"] != FORMAT:
        raise ValueError(f"{where}: format {data['format']!r}: this reader reads {FORMAT!r}")
    if not isinstance(data.get("plant"), dict):
        raise ValueError(f"{where}: no [plant] table of parameter values")
    plant = _plant_items(data["plant"], where)
    values = plant_values(plant, f"{where}: [plant]", f"{where}: [plant] the values together")
    calibration = _calibration_table(data.get("calibration", {}), values, where)
    return values, calibration


def read_plant(path: Path | str) -> dict[str, float | int]:
    """The plant parameter values of a plant file (format v1, docs/plant-file.md).

    Args:
        path: The TOML file.

    Returns:
        Parameter name -> value, in the file's order: an int for the integer parameters
        (:data:`twin.scenarios.parameters.INTEGER`), a float for the others.

    Raises:
        ValueError: One line naming the file (and the key): not readable, not TOML (with
            tomllib's line and column), no or another ``format``, an unknown table or key,
            a name that is not a plant parameter (state, seed, fault, ``ctrl.``), a value
            that is not a number, a bool, an integer parameter given with a decimal point,
            a non-finite value, one outside its domain or refused by ``PlantConfig``.
    """
    return read_plant_file(path)[0]


def _number(value: float | int) -> str:
    """TOML text of a checked value: ``repr`` (exact round trip) of a float, or an int."""
    return str(value) if isinstance(value, int) else repr(float(value))


def _comment(lines: Iterable[str]) -> list[str]:
    """Each text line as a ``# ...`` TOML comment (embedded line breaks split)."""
    out = []
    for line in lines:
        for part in str(line).splitlines() or [""]:
            out.append(f"# {part}".rstrip())
    return out


def plant_text(
    values: Mapping[str, Any],
    *,
    comment_lines: Iterable[str] = (),
    calibration: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """The TOML text :func:`write_plant` writes (checked values, PARAMETERS order).

    Raises:
        ValueError: A bad value or calibration entry (one line naming it).
    """
    checked = plant_values(values.items(), "plant value", "plant values together")
    unknown = set(calibration or {}) - set(checked)
    if unknown:
        raise ValueError(f"calibration of {sorted(unknown)[0]}: not a value of the plant")
    order = [n for n in plant_names() if n in checked] + sorted(n for n in checked if per_part(n))
    lines = [
        "# A plant of the passive-arm twin; read by --plant (format: docs/plant-file.md).",
        *_comment(comment_lines),
        f'format = "{FORMAT}"',
        "",
        "[plant]",
    ]
    lines += [f"{_key(n)} = {_number(checked[n])}  # {_meaning(n)}" for n in order]
    for name in [n for n in order if n in (calibration or {})]:
        std = calibration[name].get("std")  # type: ignore[index]
        extra = set(calibration[name]) - set(CALIBRATION_KEYS)  # type: ignore[index]
        if extra:
            raise ValueError(f"calibration of {name}: unknown key {sorted(extra)[0]!r}")
        if std is not None and not float(std) >= 0:  # NaN too
            raise ValueError(f"calibration of {name}: std must be >= 0, got {std!r}")
        known = std is not None and math.isfinite(float(std))
        lines += ["", f"[calibration.{_key(name)}]"]
        text = repr(float(std)) if known else '"' + NOT_IDENTIFIABLE + '"'
        lines.append(f"std = {text}")
    return "\n".join(lines) + "\n"


def _key(name: str) -> str:
    """A TOML key: a per-part name quoted (``"link3.mass_scale"``), else bare."""
    return f'"{name}"' if per_part(name) else name


def _meaning(name: str) -> str:
    """A plant value's comment: its parameter's meaning (a part's: its kind)."""
    if not per_part(name):
        return PARAMETERS[name][3]
    part, kind = name.split(".", 1)
    return f"{kind.replace('_', ' ')} of {part} (docs/arms.md)"


def write_plant(
    path: Path | str,
    values: Mapping[str, Any],
    *,
    comment_lines: Iterable[str] = (),
    calibration: Mapping[str, Mapping[str, Any]] | None = None,
) -> None:
    """Writes a plant file atomically (temporary file, fsync, rename).

    Args:
        path: The file (``.toml``).
        values: Plant parameter -> value (checked as :func:`read_plant` checks them;
            written in :data:`PARAMETERS` order, floats with ``repr``, each with its
            meaning and unit as a comment).
        comment_lines: Header comment lines (which logs, when, the twin's version).
        calibration: Parameter -> ``{"std": float or None}``, written as
            ``[calibration.NAME]`` tables; a std that is None or not finite is written
            ``"not identifiable"``.

    Raises:
        ValueError: A bad value or calibration entry (nothing is written).
        twin.fileio.OutputError: The file cannot be written (one line).
    """
    atomic_write(path, plant_text(values, comment_lines=comment_lines, calibration=calibration))
