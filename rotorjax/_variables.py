"""The one table of result variables: each diagnostic's name, units and meaning.

`grid`, `bifurcation`, grid-study stores and the command line's JSON all label their
results from here.
"""

from ._classify import MOTIONS, RUB_FORMS
from ._solution import STATUS_NAMES

#: name: xarray attributes (units, long_name, flag_meanings for integer codes).
VARIABLES = {
    "strobe": {"units": "m", "long_name": "the chosen state at t = kT"},
    "poincare": {"long_name": "state at t = kT (STATE_NAMES; m, m/s)"},
    "y_final": {"long_name": "state at the end of the recorded window (m, m/s)"},
    "ys": {"long_name": "state at the sample times (m, m/s)"},
    "ts": {"units": "s", "long_name": "sample times"},
    "contact_fraction": {"units": "1", "long_name": "share of the recorded window in contact"},
    "max_penetration": {"units": "m", "long_name": "largest penetration p = δ − δ0"},
    "max_deflection": {"units": "m", "long_name": "largest disc deflection sqrt(z1² + y1²)"},
    "max_normal_force": {"units": "N", "long_name": "normal force at the largest penetration"},
    "n_contact_changes": {"units": "1", "long_name": "contact onsets plus losses"},
    "first_contact_time": {"units": "s", "long_name": "first contact onset (inf: none)"},
    "status": {"flag_meanings": " ".join(STATUS_NAMES), "long_name": "solver status"},
    "n_transient": {"units": "revolutions", "long_name": "transient revolutions run"},
    "converged": {"units": "1", "long_name": "the recorded window is periodic"},
    "period": {"units": "revolutions", "long_name": "stroboscopic period (0: none <= 8)"},
    "settling_period": {"units": "revolutions", "long_name": "period being settled on (0: none)"},
    "rub_form": {"flag_meanings": " ".join(RUB_FORMS), "long_name": "rub form"},
    "lyapunov": {"units": "1/s", "long_name": "largest Lyapunov exponent"},
    "chaos_threshold": {"units": "1/s", "long_name": "exponent above which it is chaotic"},
    "motion": {"flag_meanings": " ".join(MOTIONS), "long_name": "motion type"},
}

#: Units of the swept axes.
AXIS_UNITS = {"omega": "rad/s", "E_coating": "Pa", "k_s": "N/m", "beta": "1", "E1": "Pa",
              "E2": "Pa"}  # fmt: skip

_SUFFIX = {"m": "_m", "N": "_N"}


def attrs(name: str) -> dict:
    """The xarray attributes of variable `name`."""
    return dict(VARIABLES[name])


def json_key(name: str) -> str:
    """The command line's JSON key of `name`: the name with its units (`max_penetration_m`)."""
    return name + _SUFFIX.get(VARIABLES[name].get("units", ""), "")


def class_name(name: str, code: int) -> str:
    """The name behind an integer code of a coded variable (`status`, `rub_form`, `motion`)."""
    return VARIABLES[name]["flag_meanings"].split()[int(code)]
