"""One colour per controller, everywhere: the palette every figure of fosmc draws with.

A reader who has learnt that the proposed controller is green in Figure 1 must find it green
in the Monte Carlo histograms, the physics section, the sensitivity bars, the quick look of
``fosmc simulate`` and the examples. Every figure therefore takes a controller's colour and
line style from here (:func:`color`, :func:`line_style`), never from matplotlib's colour cycle.

Colours are the Tableau-10 set (matplotlib's ``tab:`` names) for the paper's controllers and
ColorBrewer's Dark2 tones for the tournament's rivals, distinct under the common forms of
colour blindness when paired with the line styles below. A controller not listed (a
plug-in) gets one of the :data:`SPARE` colours, picked by a hash of its name, so it too is
drawn the same way in every figure. The colours that are not controllers — the reference, a
controller's variant — are listed too, so that none of them reuses a controller's colour.

References
----------
.. [1] M. Stone, "How we designed the new color palettes in Tableau 10", 2016 (the ``tab:``
   colours).
"""

from __future__ import annotations

import zlib

__all__ = ["COLORS", "LINESTYLES", "OTHER", "REFERENCE", "SPARE", "color", "line_style"]

#: The colour of each shipped controller.
COLORS: dict[str, str] = {
    "ntsmc": "tab:blue",
    "proposed_delta0": "tab:orange",
    "proposed": "tab:green",
    "proposed_integer": "tab:purple",
    "proposed_no_nn": "tab:brown",
    "proposed_delta0_matched": "tab:pink",
    "proposed_no_nn_matched": "tab:olive",
    # the rivals of the tournament (issue 19): ColorBrewer Dark2 and darker tones, none of the above or SPARE
    "smc": "#d95f02",
    "super_twisting": "#e7298a",
    "ctc_pd": "#a6761d",
    "ctc_pid": "#66a61e",
    "lqr": "#666666",
    "nmpc": "#08306b",
    "adaptive_nn_smc": "#6a3d9a",
    # the full-pose controllers: a tone of the colour of the chart controller of their role (the
    # baseline light blue, the second method light orange, fosmc's own dark green), none of the above
    "kanayama_pd": "#6baed6",
    "backstepping": "#fdae6b",
    "pose_fosmc": "#00441b",
    # pose_fosmc's ablations: a dark tone of the colour of the chart ablation of the same piece
    "pose_fosmc_delta0": "#8c2d04",
    "pose_fosmc_delta0_matched": "#c51b7d",
    "pose_fosmc_integer": "#3f007d",
    "pose_fosmc_no_nn": "#543005",
}
#: The line style of each shipped controller (a curve that lies under another stays visible).
LINESTYLES: dict[str, str] = {
    "ntsmc": "--",
    "proposed_delta0": "-.",
    "proposed": "-",
    "proposed_integer": ":",
    "proposed_no_nn": ":",
    "proposed_delta0_matched": (0, (5, 1, 1, 1, 1, 1)),
    "proposed_no_nn_matched": (0, (3, 1, 1, 1)),
    "smc": "--",
    "super_twisting": "-.",
    "ctc_pd": ":",
    "ctc_pid": (0, (5, 2)),
    "lqr": (0, (1, 1)),
    "nmpc": (0, (8, 2, 2, 2)),
    "adaptive_nn_smc": (0, (4, 1, 1, 1, 1, 1)),
    "kanayama_pd": "--",
    "backstepping": "-.",
    "pose_fosmc": "-",
    "pose_fosmc_delta0": "-.",
    "pose_fosmc_delta0_matched": (0, (5, 1, 1, 1, 1, 1)),
    "pose_fosmc_integer": ":",
    "pose_fosmc_no_nn": ":",
}
#: The desired signals (references): black, drawn wide and faint under the controllers.
REFERENCE = "black"
#: Colours for what is not a controller (the other derivative form of one controller).
OTHER = ("tab:cyan",)
#: Colours of controllers fosmc does not ship (a plug-in), picked by a hash of the name.
SPARE = ("tab:red", "tab:gray", "#1b9e77", "#7570b3", "#e6ab02")


def color(name: str) -> str:
    """The colour of controller ``name``; for one fosmc does not ship, a :data:`SPARE` colour picked by
    the CRC-32 of its name, so that it keeps it from figure to figure and from run to run."""
    if name in COLORS:
        return COLORS[name]
    return SPARE[zlib.crc32(name.encode("utf-8")) % len(SPARE)]


def line_style(name: str) -> dict:
    """``dict(color=…, linestyle=…)`` of controller ``name``, for ``Axes.plot``."""
    return {"color": color(name), "linestyle": LINESTYLES.get(name, "-")}
