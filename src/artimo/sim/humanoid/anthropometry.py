"""Segment masses, centres of mass and radii of gyration of the human body: de Leva (1996), Table 4.

de Leva P. (1996), "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", Journal of
Biomechanics 29(9):1223-1230 (``docs/references.md#anthropometry``). The table adjusts Zatsiorsky and
Seluyanov's gamma-scanner measurements of living subjects (100 young men, 15 young women) to joint-centre
endpoints. Each row: the segment's mean length (mm, of the table's mean subject: 1741 mm, 73.0 kg men;
1735 mm, 61.9 kg women), its mass (% of body mass), its centre of mass (% of the length from the first,
proximal endpoint) and its radii of gyration about the sagittal, transverse and longitudinal axes
(% of the length). The head is the table's second definition (vertex to the seventh cervical vertebra,
so it takes the neck); the trunk runs from the suprasternale to the mid point of the hip joint centres.
The eight segment kinds' masses (hands, arms and legs counted twice) add up to 100.00 % (men) and
99.99 % (women).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from artimo.errors import SimulationError

__all__ = ["DE_LEVA_FEMALE", "DE_LEVA_MALE", "SEGMENT_KINDS", "AnthropometricTable", "SegmentRow", "table_for"]

#: The segment kinds of the table; arms and legs come in pairs.
SEGMENT_KINDS = ("head", "trunk", "upper_arm", "forearm", "hand", "thigh", "shank", "foot")
_PAIRED = {"upper_arm", "forearm", "hand", "thigh", "shank", "foot"}


@dataclass(frozen=True)
class SegmentRow:
    """One segment of the table.

    Attributes:
        length_mm: mean length of the table's subjects, mm (between the endpoints named in ``endpoints``).
        mass_pct: mass, % of the body mass.
        com_pct: centre of mass from the proximal endpoint, % of the length.
        r_sagittal_pct, r_transverse_pct, r_longitudinal_pct: radii of gyration about the centre of mass,
            % of the length.
        endpoints: the proximal and distal endpoints as de Leva names them.
    """

    length_mm: float
    mass_pct: float
    com_pct: float
    r_sagittal_pct: float
    r_transverse_pct: float
    r_longitudinal_pct: float
    endpoints: tuple[str, str]


@dataclass(frozen=True)
class AnthropometricTable:
    """A table of segment rows and the mean subject it was measured on.

    Attributes:
        name: ``"de_leva_male"`` or ``"de_leva_female"``.
        stature_mm: the subjects' mean stature, mm.
        body_mass_kg: their mean body mass, kg.
        rows: per segment kind (:data:`SEGMENT_KINDS`), its row.
    """

    name: str
    stature_mm: float
    body_mass_kg: float
    rows: dict[str, SegmentRow]

    def mass_fraction(self, kind: str) -> float:
        """The segment's share of the body mass (one side), normalised so all segments add up to 1."""
        total = sum(r.mass_pct * (2 if k in _PAIRED else 1) for k, r in self.rows.items())
        return self.rows[kind].mass_pct / total

    def length_fraction(self, kind: str) -> float:
        """The segment's mean length as a fraction of the mean stature."""
        return self.rows[kind].length_mm / self.stature_mm


def _row(length, mass, com, rs, rt, rl, a, b) -> SegmentRow:
    return SegmentRow(length, mass, com, rs, rt, rl, (a, b))


#: de Leva (1996) Table 4, men.
DE_LEVA_MALE = AnthropometricTable(
    name="de_leva_male",
    stature_mm=1741.0,
    body_mass_kg=73.0,
    rows={
        "head": _row(242.9, 6.94, 50.02, 30.3, 31.5, 26.1, "VERT", "CERV"),
        "trunk": _row(531.9, 43.46, 44.86, 37.2, 34.7, 19.1, "SUPR", "MIDH"),
        "upper_arm": _row(281.7, 2.71, 57.72, 28.5, 26.9, 15.8, "SJC", "EJC"),
        "forearm": _row(268.9, 1.62, 45.74, 27.6, 26.5, 12.1, "EJC", "WJC"),
        "hand": _row(86.2, 0.61, 79.00, 62.8, 51.3, 40.1, "WJC", "MET3"),
        "thigh": _row(422.2, 14.16, 40.95, 32.9, 32.9, 14.9, "HJC", "KJC"),
        "shank": _row(434.0, 4.33, 44.59, 25.5, 24.9, 10.3, "KJC", "LMAL"),
        "foot": _row(258.1, 1.37, 44.15, 25.7, 24.5, 12.4, "HEEL", "TTIP"),
    },
)

#: de Leva (1996) Table 4, women.
DE_LEVA_FEMALE = AnthropometricTable(
    name="de_leva_female",
    stature_mm=1735.0,
    body_mass_kg=61.9,
    rows={
        "head": _row(243.7, 6.68, 48.41, 27.1, 29.5, 26.1, "VERT", "CERV"),
        "trunk": _row(529.3, 42.57, 41.51, 35.7, 33.9, 17.1, "SUPR", "MIDH"),
        "upper_arm": _row(275.1, 2.55, 57.54, 27.8, 26.0, 14.8, "SJC", "EJC"),
        "forearm": _row(264.3, 1.38, 45.59, 26.1, 25.7, 9.4, "EJC", "WJC"),
        "hand": _row(78.0, 0.56, 74.74, 53.1, 45.4, 33.5, "WJC", "MET3"),
        "thigh": _row(368.5, 14.78, 36.12, 36.9, 36.4, 16.2, "HJC", "KJC"),
        "shank": _row(432.3, 4.81, 44.16, 27.1, 26.7, 9.3, "KJC", "LMAL"),
        "foot": _row(228.3, 1.29, 40.14, 29.9, 27.9, 13.9, "HEEL", "TTIP"),
    },
)


def table_for(name: Literal["de_leva_male", "de_leva_female"]) -> AnthropometricTable:
    """The table called ``name``.

    Raises:
        SimulationError: an unknown name, listing the known ones.
    """
    for t in (DE_LEVA_MALE, DE_LEVA_FEMALE):
        if t.name == name:
            return t
    raise SimulationError(f"unknown anthropometric table {name!r}; expected 'de_leva_male' or 'de_leva_female'")
