"""Design recipes: every setting of the K(alpha) synthesis in one TOML file.

A recipe has the tables ``[problem]``, ``[start]``, ``[tuning]``, ``[poles]``, ``[levels]`` and
``[robust]``,
each with every key of :data:`SCHEMA`, and optional ``[quick.<table>]`` tables that override keys
for ``--quick`` runs. :func:`load_recipe` reads one with :mod:`tomllib` and refuses, in one
:class:`RecipeError` naming the file and the key, a syntax error, an unknown or missing key, a
value of the wrong type and one out of range. :meth:`DesignRecipe.design_options` turns it into
the keywords of :func:`~flexreshape.design.synthesis.design_controller`.

The pipeline's recipe for the ESA plate is :data:`ESA_PLATE` (package data,
``flexreshape/recipes/esa_plate.toml``).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import RecipeError
from ..tomlcheck import check_table, number

__all__ = ["ESA_PLATE", "SCHEMA", "DesignRecipe", "RecipeError", "load_recipe"]

ESA_PLATE = Path(__file__).resolve().parent.parent / "recipes" / "esa_plate.toml"


_number = number


def _alphas(v):
    if not isinstance(v, list) or not all(_number(-1, 1)(x) is None for x in v):
        return "a list of alphas in [-1, 1]"
    return None


def _nonempty_alphas(v):
    return _alphas(v) or (None if v else "a non-empty list of alphas in [-1, 1]")


def _widths(v):
    if not isinstance(v, list) or not all(_number(0, 1, lo_open=True, hi_open=True)(x) is None for x in v):
        return "a list of grid widths in (0, 1)"
    return None


def _choice(*options):
    def check(v):
        return None if isinstance(v, str) and v in options else "one of " + ", ".join(map(repr, options))
    return check


def _boolean(v):
    return None if isinstance(v, bool) else "true or false"


def _band(v):
    if (isinstance(v, list) and len(v) == 2 and all(_number(0)(x) is None for x in v)
            and v[0] < v[1]):
        return None
    return "a list [lo, hi] of two frequencies in Hz with 0 <= lo < hi"


def _blocks(v):
    if v in ("auto", "all") or (isinstance(v, list) and v and all(isinstance(x, str) and x for x in v)):
        return None
    return "'auto', 'all' or a non-empty list of real block names"


# table -> key -> check (None: the value fits; else what was expected)
SCHEMA = {
    "problem": {
        "alphas": _nonempty_alphas,
        "n_samples": _number(0, integer=True),
        "epsilon": _number(0, 1),
        "order": _number(1, integer=True),
        "stability_alphas": _alphas,
        "stability_weight": _number(0, 1, lo_open=True),
        "stability_effort_weight": _number(0, 1, lo_open=True),
    },
    "start": {
        "initial": _choice("modal", "zero"),
        "modal_damping": _number(0, 1, lo_open=True, hi_open=True),
        "continuation": _widths,
        "step_iter": _number(1, integer=True),
        "growth": _number(1),
        "fallback_direct": _boolean,
    },
    "tuning": {
        "starts": _number(1, integer=True),
        "max_iter": _number(1, integer=True),
        "minimal": _boolean,
        "warm_start": _boolean,
    },
    "poles": {
        "alphas": _alphas,
        "fraction": _number(0, lo_open=True),
        "band_hz": _band,
        "min_damping": _number(0, 1, hi_open=True),
    },
    "levels": {
        "lower_bound": _choice("nominal", "all", "none"),
        "lower_bound_runs": _number(1, 3, integer=True),
    },
    "robust": {
        "method": _choice("channels", "worst_case"),
        "alphas": _alphas,
        "blocks": _blocks,
        "level": _number(0, 1, lo_open=True),
        "rounds": _number(0, integer=True),
        "iterations": _number(1, integer=True),
        "max_channels": _number(1, integer=True),
        "accept": _number(0),
        "extra": _number(0, integer=True),
    },
}


@dataclass(frozen=True)
class DesignRecipe:
    """A validated design recipe.

    Attributes
    ----------
    path : Path
        The file it was read from.
    settings : dict
        ``table -> key -> value`` of the full runs.
    quick : dict
        ``table -> key -> value`` that ``--quick`` runs take instead.
    """

    path: Path
    settings: dict
    quick: dict

    def values(self, quick: bool = False) -> dict:
        """``table -> key -> value`` of a full (or, with ``quick``, a quick) run."""
        over = self.quick if quick else {}
        return {t: {**keys, **over.get(t, {})} for t, keys in self.settings.items()}

    def design_options(self, quick: bool = False) -> dict:
        """Keywords of :func:`~flexreshape.design.synthesis.design_controller` (all but
        ``initial``, ``seed`` and ``progress``: the modal start needs the reference model, see
        :meth:`start`)."""
        v = self.values(quick)
        p, s, t, lv, r = v["problem"], v["start"], v["tuning"], v["levels"], v["robust"]
        opts = dict(alphas=tuple(float(a) for a in p["alphas"]), n_samples=p["n_samples"],
                    epsilon=float(p["epsilon"]), order=p["order"], starts=t["starts"],
                    max_iter=t["max_iter"], step_iter=s["step_iter"], growth=float(s["growth"]),
                    continuation=tuple(float(c) for c in s["continuation"]),
                    lower_bound=lv["lower_bound"], lower_bound_runs=lv["lower_bound_runs"])
        if p["stability_alphas"]:
            opts.update(stability_alphas=tuple(float(a) for a in p["stability_alphas"]),
                        stability_weight=float(p["stability_weight"]),
                        stability_effort_weight=float(p["stability_effort_weight"]))
        opts.update(minimal=t["minimal"], warm_start=t["warm_start"])
        pf = v["poles"]
        if pf["alphas"]:
            from .pole_floor import DecayFloor

            opts["poles"] = DecayFloor(tuple(float(a) for a in pf["alphas"]), float(pf["fraction"]),
                                       tuple(float(b) for b in pf["band_hz"]),
                                       float(pf["min_damping"]))
        if r["alphas"]:
            opts.update(robust_alphas=tuple(float(a) for a in r["alphas"]),
                        robust_blocks=None if r["blocks"] == "all" else
                        r["blocks"] if isinstance(r["blocks"], str) else tuple(r["blocks"]),
                        robust_level=float(r["level"]), robust_rounds=r["rounds"],
                        robust_iter=r["iterations"], robust_max=r["max_channels"],
                        robust_accept=float(r["accept"]) if r["accept"] > 0 else None,
                        robust_extra=r["extra"], robust_method=r["method"])
        return opts

    def start(self, quick: bool = False) -> tuple[str, float, bool]:
        """``(initial, modal_damping, fallback_direct)`` of the ``[start]`` table."""
        s = self.values(quick)["start"]
        return s["initial"], float(s["modal_damping"]), s["fallback_direct"]


def _check_table(path, name, table, *, complete: bool) -> dict:
    return check_table(path, "recipe", name, table, SCHEMA[name.removeprefix("quick.")], RecipeError,
                       complete=complete)


def load_recipe(path=None) -> DesignRecipe:
    """Read and check a design recipe (default: :data:`ESA_PLATE`).

    Parameters
    ----------
    path : str or Path, optional

    Returns
    -------
    DesignRecipe

    Raises
    ------
    RecipeError
        (a ValueError) naming the file and, where one is at fault, the table and key: a file that
        cannot be read or is not TOML, an unknown table or key, a missing key, a value of the
        wrong type or out of range.
    """
    path = Path(ESA_PLATE if path is None else path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RecipeError(f"recipe {path}: cannot be read ({exc.strerror or exc})") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RecipeError(f"recipe {path}: not valid TOML ({exc})") from exc
    unknown = [k for k in doc if k not in SCHEMA and k != "quick"]
    if unknown:
        raise RecipeError(f"recipe {path}: unknown table [{unknown[0]}] (known: "
                          f"{', '.join(SCHEMA)}, quick)")
    settings = {}
    for name in SCHEMA:
        if name not in doc:
            raise RecipeError(f"recipe {path}: lacks the table [{name}]")
        settings[name] = _check_table(path, name, doc[name], complete=True)
    quick = doc.get("quick", {})
    if not isinstance(quick, dict):
        raise RecipeError(f"recipe {path}: quick must be a table of tables")
    for name in quick:
        if name not in SCHEMA:
            raise RecipeError(f"recipe {path}: unknown table [quick.{name}] (known: "
                              f"{', '.join('quick.' + n for n in SCHEMA)})")
    quick = {name: _check_table(path, f"quick.{name}", t, complete=False) for name, t in quick.items()}
    return DesignRecipe(path, settings, quick)
