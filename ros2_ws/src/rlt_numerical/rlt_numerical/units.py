"""Units of a numerical model file, and their conversion to the SI units of the rest of the graph.

Everything between the nodes is SI (m, N, s, kg). A model written in other consistent units (a published
US model in kip, inch, second) runs unchanged when its units are named: the target leaves the model and the
force and the ground acceleration enter it through these factors, at the boundary, nowhere else.
"""

from __future__ import annotations

import enum

from rlt_common.errors import ConfigError

#: 1 kip in N (1000 lbf, 1 lbf = 4.4482216152605 N exactly).
KIP_N = 4448.2216152605
#: 1 inch in m (exact).
INCH_M = 0.0254


class Units(enum.Enum):
    """A consistent set of force, length and time units (time is always the second)."""

    N_M_S = 'N-m-s'
    KIP_IN_S = 'kip-in-s'
    KN_MM_S = 'kN-mm-s'

    @property
    def length(self) -> float:
        """Metres in one length unit."""
        return {Units.N_M_S: 1.0, Units.KIP_IN_S: INCH_M, Units.KN_MM_S: 1e-3}[self]

    @property
    def force(self) -> float:
        """Newtons in one force unit."""
        return {Units.N_M_S: 1.0, Units.KIP_IN_S: KIP_N, Units.KN_MM_S: 1e3}[self]

    @property
    def mass(self) -> float:
        """Kilograms in one mass unit (force unit / (length unit / s^2): kip s^2/in, kN s^2/mm)."""
        return self.force / self.length

    @property
    def names(self) -> tuple[str, str, str]:
        """Names of the (force, length, mass) units, for messages."""
        return {Units.N_M_S: ('N', 'm', 'kg'), Units.KIP_IN_S: ('kip', 'in', 'kip s^2/in'),
                Units.KN_MM_S: ('kN', 'mm', 'kN s^2/mm')}[self]

    @classmethod
    def parse(cls, text: str, source: str = 'parameter', key: str = 'model_units') -> Units:
        """The units named ``text`` (``N-m-s``, ``kip-in-s``, ``kN-mm-s``; case-insensitive).

        Raises:
            ConfigError: naming ``source`` and ``key``, for any other text.
        """
        for u in cls:
            if str(text).strip().lower() == u.value.lower():
                return u
        raise ConfigError(source, key, f'unknown units {text!r} (known: {", ".join(u.value for u in cls)})')
