"""The colours of the twin's pictures: series hues and each controller's family.

Without rerun or matplotlib, so a picture that needs only a colour (a sweep's PNG) does not
import the recording's library: ``twin.viz.streams`` (the Rerun recordings) and
``twin.viz.sweep_png`` both take them from here.
"""

from __future__ import annotations

from typing import NamedTuple


class Hue(NamedTuple):
    """A series colour and its name (view titles say which line is which by its name)."""

    name: str
    rgb: tuple[int, int, int]


BLUE, ORANGE = Hue("blue", (31, 119, 180)), Hue("orange", (255, 127, 14))
RED, CYAN = Hue("red", (214, 39, 40)), Hue("cyan", (23, 190, 207))
GREEN, OLIVE = Hue("green", (44, 160, 44)), Hue("olive", (188, 189, 34))
PURPLE, PINK = Hue("purple", (148, 103, 189)), Hue("pink", (227, 119, 194))
BROWN, GRAY = Hue("brown", (140, 86, 75)), Hue("gray", (127, 127, 127))
BLACK = Hue("black", (20, 20, 20))

#: Colour families of the controllers in a comparison: (main, second).
FAMILIES: dict[str, tuple[Hue, Hue]] = {
    "smc": (RED, ORANGE),
    "ctc": (BLUE, CYAN),
    "pd": (GREEN, OLIVE),
    "none": (PURPLE, PINK),
    "pulse": (PURPLE, PINK),
}
SPARE_FAMILIES = ((BROWN, GRAY), (GREEN, OLIVE), (PURPLE, PINK), (BLUE, CYAN), (RED, ORANGE))
#: One colour per controller (the sweep recording's): its family's main colour.
COLORS = {name: family[0].rgb for name, family in FAMILIES.items()}
