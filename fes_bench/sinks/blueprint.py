"""Where each recorded signal goes in a Rerun recording, and the default viewer layout.

Pure functions: ``signal_layout`` maps time-series column names (``docs/outputs.md``) to
entities (one multi-series ``Scalars`` entity per panel line group); ``default_blueprint``
lays out the 3D view and one plot per group so a new user sees a useful screen at once.
Angles are shown in degrees (``q``, ``reference``...: rad in the time series), everything
else in the time series' SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import rerun as rr
import rerun.blueprint as rrb

#: Time-series prefixes that are joint angles, in the order their series are listed.
ANGLE_PREFIXES: tuple[str, ...] = ("q", "reference", "measured", "reference_model", "prediction")
#: Muscle-signal prefixes with their entity (below ``signals/``) and unit.
MUSCLE_PREFIXES: dict[str, tuple[str, str]] = {
    "excitation": ("excitation/total", "1"),
    "excitation_fes": ("excitation/fes", "1"),
    "excitation_voluntary": ("excitation/voluntary", "1"),
    "excitation_tremor": ("excitation/tremor", "1"),
    "excitation_baseline": ("excitation/baseline", "1"),
    "excitation_requested": ("excitation/requested", "1"),
    "excitation_clipped": ("excitation/clipped", "0/1"),
    "activation": ("activation", "1"),
    "fes_activation": ("fes_activation", "1"),
    "fatigue": ("stimulation/fatigue", "1"),
    "tendon_force": ("tendon_force", "N"),
    "fiber_length": ("fiber_length", "m"),
    "mtu_length": ("mtu_length", "m"),
    "mtu_velocity": ("mtu_velocity", "m/s"),
}
EXCITATION_KINDS: tuple[str, ...] = ("total", "fes", "voluntary", "tremor", "baseline", "requested", "clipped")

Rgb = tuple[int, int, int]

#: One colour per Arm26 muscle (extensors blue/cyan/purple, flexors red/orange/green), the
#: same in every panel.
MUSCLE_COLORS: dict[str, Rgb] = {
    "TRIlong": (31, 119, 180),
    "TRIlat": (23, 190, 207),
    "TRImed": (148, 103, 189),
    "BIClong": (214, 39, 40),
    "BICshort": (255, 127, 14),
    "BRA": (44, 160, 44),
}
#: Mid-tone colours, readable on the viewer's light and dark themes.
ANGLE_COLORS: dict[str, Rgb] = {
    "q": (20, 90, 220),
    "reference": (40, 170, 70),
    "measured": (150, 150, 150),
    "reference_model": (0, 175, 200),
    "prediction": (240, 140, 0),
}
COMPANION_COLOR: Rgb = (230, 80, 200)
_CYCLE: tuple[Rgb, ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (127, 127, 127),
)


@dataclass(frozen=True)
class SeriesGroup:
    """One ``Scalars`` entity: several time-series columns plotted together.

    Attributes:
        path: entity path (below ``/``), e.g. ``signals/joints/r_elbow_flex/angle``.
        columns: source columns, one series (instance) each.
        names: series names shown in the legend.
        scale: factor from the time-series value to the logged one (rad -> deg: 180/pi).
        unit: unit of the logged values.
        colors: one RGB per series.
    """

    path: str
    columns: tuple[str, ...]
    names: tuple[str, ...]
    scale: float
    unit: str
    colors: tuple[Rgb, ...]


def _part(name: str) -> str:
    return rr.escape_entity_path_part(name)


def _colors(names: Sequence[str], table: dict[str, Rgb]) -> tuple[Rgb, ...]:
    return tuple(table.get(n, _CYCLE[i % len(_CYCLE)]) for i, n in enumerate(names))


def signal_layout(columns: Iterable[str], controller: str) -> tuple[SeriesGroup, ...]:
    """Group time-series ``columns`` into entities (every column but ``time`` lands in one).

    ``controller`` is the controller name of ``controller.<name>.<key>`` columns; a key
    ``group.rest`` goes to ``signals/controller/<group>`` as series ``rest``.
    """
    cols = [c for c in columns if c != "time"]
    groups: list[SeriesGroup] = []
    taken: set[str] = set()

    def add(path: str, members: list[tuple[str, str]], scale: float, unit: str, table: dict[str, Rgb]) -> None:
        if not members:
            return
        names = tuple(n for _, n in members)
        groups.append(SeriesGroup(path, tuple(c for c, _ in members), names, scale, unit, _colors(names, table)))
        taken.update(c for c, _ in members)

    deg = 180.0 / math.pi
    joints = list(dict.fromkeys(c.split(".", 1)[1] for c in cols if c.startswith("q.")))
    for j in joints:
        add(f"signals/joints/{_part(j)}/angle",
            [(f"{p}.{j}", p) for p in ANGLE_PREFIXES if f"{p}.{j}" in cols], deg, "deg", ANGLE_COLORS)
    add("signals/joint_velocity", [(c, c.split(".", 1)[1]) for c in cols if c.startswith("qdot.")], deg, "deg/s", {})
    for prefix, (path, unit) in MUSCLE_PREFIXES.items():
        add(f"signals/{path}", [(c, c.split(".", 1)[1]) for c in cols if c.split(".", 1)[0] == prefix],
            1.0, unit, MUSCLE_COLORS)
    # the stimulator, per channel: pulses sent and the pulse value (stim.<channel>.<quantity>)
    stim = [c for c in cols if c.startswith("stim.") and c.count(".") == 2]
    for quantity, unit in (("pulse", "0/1"), ("pulse_width_us", "us"), ("current_ma", "mA")):
        add(f"signals/stimulation/{quantity}", [(c, c.split(".")[1]) for c in stim if c.endswith("." + quantity)],
            1.0, unit, {})
    add("signals/command", [(c, c.split(".", 1)[1]) for c in cols if c.startswith("command.")], 1.0, "1", {})
    add("signals/torque", [(c, c.split(".", 1)[1]) for c in cols if c.startswith("torque.")], 1.0, "N m", {})
    head = f"controller.{controller}."
    by_group: dict[str, list[tuple[str, str]]] = {}
    for c in cols:
        if c.startswith(head):
            key = c[len(head):]
            group, _, rest = key.partition(".")
            by_group.setdefault(group, []).append((c, rest or group))
    for group, members in by_group.items():
        add(f"signals/controller/{_part(group)}", members, 1.0, "", {})
    other: dict[str, list[tuple[str, str]]] = {}
    for c in cols:
        if c not in taken:
            prefix, _, rest = c.partition(".")
            other.setdefault(prefix, []).append((c, rest or prefix))
    for prefix, members in other.items():
        add(f"signals/other/{_part(prefix)}", members, 1.0, "", {})
    return tuple(groups)


@dataclass(frozen=True)
class Camera:
    """Initial 3D eye (m, world frame; Y up as in OpenSim)."""

    position: tuple[float, float, float]
    look_target: tuple[float, float, float]


def _series_view(origin: str, name: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=f"/{origin}", name=name, plot_legend=rrb.PlotLegend(corner="LeftTop"))


def default_blueprint(groups: Sequence[SeriesGroup], joints: Sequence[str], camera: Camera,
                      extra: Sequence[tuple[str, str]] = ()) -> rrb.Blueprint:
    """The default layout: the arm in 3D on the left, signals on the right.

    Right column, top to bottom: one plot per joint in ``joints`` (angle with reference,
    measurement, reference model, predictor output, no-FES twin), excitations (tabs: total,
    FES, voluntary, tremor, ...), activation and tendon force side by side, then tabs with
    controller internals, commands, tremor band power and the rest. ``extra`` adds
    ``(entity, title)`` tabs at the end (band power, text documents).
    """
    paths = {g.path: g for g in groups}
    joint_views = [_series_view(f"signals/joints/{_part(j)}", f"{j} angle (deg)") for j in joints
                   if f"signals/joints/{_part(j)}/angle" in paths]
    excitation = [_series_view(f"signals/excitation/{k}", f"excitation: {k}") for k in EXCITATION_KINDS
                  if f"signals/excitation/{k}" in paths]
    muscles = [_series_view(p, title) for p, title in (("signals/activation", "activation"),
                                                       ("signals/fes_activation", "stimulated activation"),
                                                       ("signals/tendon_force", "tendon force (N)"))
               if p in paths]
    stimulation = [_series_view(p, title) for p, title in (("signals/stimulation/pulse_width_us", "pulse width (us)"),
                                                           ("signals/stimulation/current_ma", "current (mA)"),
                                                           ("signals/stimulation/pulse", "pulses"),
                                                           ("signals/stimulation/fatigue", "force capacity left"))
                   if p in paths]
    tabs: list[rrb.View] = []
    for g in groups:
        if g.path.startswith("signals/controller/"):
            tabs.append(_series_view(g.path, f"controller: {g.path.rsplit('/', 1)[1]}"))
    seen_main = ({f"signals/excitation/{k}" for k in EXCITATION_KINDS}
                 | {"signals/activation", "signals/fes_activation", "signals/tendon_force"}
                 | {"signals/stimulation/" + q for q in ("pulse_width_us", "current_ma", "pulse", "fatigue")})
    for path, title in extra:
        tabs.append(_series_view(path, title) if path.startswith("signals/") else
                    rrb.TextDocumentView(origin=f"/{path}", name=title))
    for g in groups:
        if (g.path.startswith(("signals/joints/", "signals/controller/")) or g.path in seen_main):
            continue
        tabs.append(_series_view(g.path, f"{g.path.split('/', 1)[1].replace('/', ': ')} ({g.unit})"
                                 if g.unit else g.path.split("/", 1)[1]))
    right: list[rrb.Container | rrb.View] = list(joint_views)
    shares: list[float] = [2.0] * len(joint_views)
    if excitation:
        right.append(rrb.Tabs(*excitation, name="excitation"))
        shares.append(2.0)
    if stimulation:
        right.append(rrb.Horizontal(*stimulation, name="stimulator"))
        shares.append(1.6)
    if muscles:
        right.append(rrb.Horizontal(*muscles, name="muscles"))
        shares.append(2.0)
    if tabs:
        right.append(rrb.Tabs(*tabs, name="more"))
        shares.append(1.6)
    arm = rrb.Spatial3DView(
        origin="/world",
        name="arm (3D)",
        eye_controls=rrb.EyeControls3D(position=camera.position, look_target=camera.look_target,
                                       eye_up=(0.0, 1.0, 0.0)),
    )
    layout = rrb.Horizontal(arm, rrb.Vertical(*right, row_shares=shares), column_shares=[2.0, 3.0])
    return rrb.Blueprint(
        layout,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
        auto_views=False,
    )
