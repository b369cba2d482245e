"""The scene-file reference (docs/scenes.md), generated from the schema so that it cannot drift.

``render()`` returns the Markdown of docs/scenes.md: one table per TOML table of ``scene.TOML_KEYS``
(every key with its type, default, unit, allowed range and meaning), then the keys of the ``[sweep]``
and ``[map]`` tables.  Types and defaults are read from the ``Scene`` dataclass and the name lists
from ``validate`` / ``schemes`` / ``drive`` where they live; units, ranges and meanings are written
here, one entry per key (``KEYS``; an effect's own keys come with its registry entry,
``effects.SceneField.doc``), and a key of the schema without an entry is an error.

    python -m warp_filament.scene_doc > docs/scenes.md

``tests/test_docs.py`` fails when docs/scenes.md differs from ``render()`` or misses a schema key.
"""
from __future__ import annotations

from dataclasses import MISSING, fields

from . import mapping, sweep, validate
from .drive import PROTOCOLS
from .effects import scene_fields as effect_fields
from .scene import TOML_KEYS, Scene
from .schemes import PREDICTOR_EXTRA, SCHEMES


def _names(values) -> str:
    return " | ".join(f'`"{v}"`' for v in values)


# "table.key" -> (unit, allowed values / range, default where the dataclass's is not the whole story,
# meaning).  "-": dimensionless.  Units: length L, time tau = eta_perp L^4 / E_b, force E_b / L^2.
KEYS = {
    "filament.n_segments": ("-", f"integer in [3, {validate.MAX_SEGMENTS}]", None,
                            "N, the number of rigid links (link length h = 1 / N)"),
    "filament.gamma": ("-", "(0, 100]", None, "drag anisotropy eta_par / eta_perp"),
    "filament.dimension": ("-", "2 or 3", None,
                           "2: the planar model (docs/model.md); 3: the 3D filament (docs/model3d.md)"),
    "filament.twist_ratio": ("-", "> 0; 3D only", "1.0", "twist stiffness / bending stiffness"),
    "filament.spin_drag": ("eta_perp L^2", "> 0; 3D only", "5e-4", "rotational drag about the tangent"),
    "filament.twist_bc": ("-", '`"free"` | `"held"`; 3D only', '"free"', "twist condition at both ends"),
    "filament.end_moment": ("E_b / L", "finite; 3D with free twist only", "0.0",
                            "dead axial end couples +-M e_x (Greenhill)"),
    "drive.bu": ("-", "> 0 (0 or absent with free ends)", "required",
                 "buckling number Bu = eta_perp L^3 V / E_b"),
    "drive.a": ("-", "[0, 1]", None, "end asymmetry: end speeds (1 - a) Bu and -(1 + a) Bu; 1 holds the proximal end"),
    "drive.t_final": ("tau", "> 0, with Bu t_final D_max < 1 (D_max = 1 at constant speed): the ends stay "
                             "less than one length apart", "0.9 / bu",
                      "final time"),
    "drive.protocol": ("-", _names(PROTOCOLS), None, "end-speed profile in time (warp_filament/drive.py)"),
    "drive.protocol_time": ("t_final", "(0, 1]; required by every protocol but constant", "none",
                            "ramp time, hold start or oscillation period"),
    "drive.ends": ("-", _names(validate.ENDS), None,
                   '"free": no end constraint and no drive (drive.bu = 0, t_final required); chain solver'),
    "clamp.c": ("E_b / L", ">= 0; required when [clamp] is present", "off",
                "clamp torque -C theta_1 at the proximal end; the table's presence compiles it in"),
    "initial.noise_variance": ("rad^2", ">= 0 (> 0 unless initial.file or free ends)", None,
                               "variance of the Gaussian noise on theta_1, alpha_2..alpha_N"),
    "initial.seed": ("-", "integer >= 0", None, "run i draws its noise from numpy default_rng([seed, i])"),
    "initial.file": ("path", ".npy array of shape (runs, N+2), finite; not in sweeps; 2D only", "none",
                     "explicit initial states q = (x_1, y_1, theta_1, alpha_2..alpha_N), relative to the scene file"),
    "initial.noise_variance_z": ("rad^2", ">= 0; 3D only", "initial.noise_variance",
                                 "out-of-plane joint noise (0: a planar start)"),
    "ensemble.runs": ("-", f"integer in [1, {validate.MAX_INDEX}]", None, "runs of the scene (a sweep: sweep.runs_per_point)"),
    "integrator.scheme": ("-", _names(sorted(SCHEMES)), None,
                          "variable-step BDF of this order (bdf1 = implicit Euler, needed by [thermal])"),
    "integrator.uniform_steps": ("-", f"integer in [growth_m + 2, {validate.MAX_STEPS}], a multiple of output.times - 1",
                         "2000 (4000 if Bu < 2), rounded up to a multiple of output.times - 1",
                         "uniform steps of the time grid, after the geometric start (which adds its own; the "
                         "run prints the total); older files' integrator.steps is read as this key"),
    "integrator.first_step": ("t_final", "(0, 1 / steps)",
                              "derived from the noise: 1e-5 of var (N+1) / (8 Bu t_final), at most 0.1 / steps",
                              "first step of the geometric start of the grid"),
    "integrator.growth_m": ("-", "integer in [1, 4096]",
                            ", ".join(f"{k}: {SCHEMES[k].growth_m}" for k in sorted(SCHEMES)),
                            "the geometric start grows by a ratio of about 1 + 1 / growth_m"),
    "integrator.max_newton": ("-", "integer in [1, 1000]", None,
                              "Newton iterations per step before the run is flagged (status 1)"),
    "integrator.precision": ("-", _names(validate.PRECISIONS), None,
                             '"mixed": float64 to tau = 0.02 (past the singular start), float32 after'),
    "integrator.solver": ("-", _names(validate.SOLVERS), None,
                          '"chain": O(N) elimination link by link; "dense": LU with pivoting, O(N^3)'),
    "integrator.newton_test": ("-", _names(validate.NEWTON_TESTS), '"carried" ("update" with the dense solver)',
                               "when a Newton iterate is accepted: last correction (update), contraction-rate "
                               "estimate from the 2nd iteration (rate) or from the 1st with the previous step's "
                               "rate (carried)"),
    "integrator.predictor_extra": ("-", "integer in [0, max for the scheme]; 2D only", f"{PREDICTOR_EXTRA} (0 with [thermal])",
                                   "the Newton start extrapolates through order + predictor_extra past states"),
    "output.times": ("-", f"integer in [2, {validate.MAX_INDEX}]", None,
                     "uniformly spaced records, 0 and t_final included"),
    "output.log_times": ("-", "integer in [0, 100000]", None, "extra records spaced in log time over the start"),
    "output.forces": ("-", "true | false", None, "record the end contact forces (f_0, f_N)"),
    "output.keep": ("-", _names(validate.KEEP), None,
                    '"final": only the last record in /q, /nodes, /forces (classes still from all records)'),
}

KEYS.update({f.toml: f.doc for f in effect_fields()})     # the effects' own keys: their registry entries

SWEEP_KEYS = {
    "sweep.runs_per_point": ("integer", "ensemble.runs", ">= 1", "runs at every point of the grid"),
    "sweep.batch_runs": ("integer", "20000", ">= 1", "runs per kernel launch batch (one batch file each)"),
    "sweep.axes.<name>": ("list of numbers, or {log = [lo, hi, n]} / {lin = [lo, hi, n]}", "required (one axis at least)",
                          f"names: {', '.join(sweep.AXES)}; at most {validate.MAX_AXIS} values, "
                          f"{validate.MAX_POINTS} points", "the grid: the product of the axes"),
}

_MAP = mapping.MapSpec(scene={}, bu_lo=0.0, bu_hi=0.0)
MAP_KEYS = {
    "map.bu": ("[lo, hi]", "required", "0 < lo < hi", "Bu range of the map"),
    "map.start_points": ("integer", str(_MAP.start_points), ">= 2", "points of the coarse log grid"),
    "map.runs_per_point": ("integer", str(_MAP.runs_per_point), ">= 1", "runs at every point"),
    "map.p_min": ("number", str(_MAP.p_min), "(0, 0.5)", "a class is present at a point when its fraction >= p_min"),
    "map.tol_log10": ("number", str(_MAP.tol_log10), "> 0", "bisect until a bracket is this narrow in log10 Bu"),
    "map.max_points": ("integer", str(_MAP.max_points), ">= 1", "at most this many points in all"),
    "map.batch_runs": ("integer", str(_MAP.batch_runs), ">= 1", "runs per kernel launch batch"),
}


def _type(field, key: str) -> str:
    t = str(field.type).replace(" | None", "")
    return {"float": "number", "int": "integer", "str": "string", "bool": "boolean"}.get(t, t) \
        if key != "initial.file" else "string (path)"


def _default(field, override) -> str:
    if override is not None:
        return override
    if field.default is MISSING or field.default is None:
        return "none"
    v = field.default
    return f'"{v}"' if isinstance(v, str) else ("true" if v is True else "false" if v is False else repr(v))


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")            # a pipe inside a table cell, code spans included


def render() -> str:
    """The Markdown of docs/scenes.md."""
    missing = [f"{t}.{k}" for t, keys in TOML_KEYS.items() for k in keys if f"{t}.{k}" not in KEYS]
    extra = [k for k in KEYS if k.split(".")[1] not in TOML_KEYS.get(k.split(".")[0], {})]
    if missing or extra:
        raise KeyError(f"scene_doc.KEYS out of step with scene.TOML_KEYS: missing {missing}, unknown {extra}")
    by_field = {f.name: f for f in fields(Scene)}
    out = ["# Scene files", "",
           "<!-- generated by `python -m warp_filament.scene_doc > docs/scenes.md`; do not edit by hand -->", "",
           "A scene is a TOML file of the tables below; every key is optional except `drive.bu`.  Unknown",
           "tables or keys, values of the wrong type and values out of range are errors that name the key;",
           "an integer key takes a whole float (`runs = 1e3`).  `--set table.key=value` changes a key for one",
           "command.  Units: length L (the filament), time tau = eta_perp L^4 / E_b, force E_b / L^2",
           "(docs/model.md); \"-\" is dimensionless, \"t_final\" a fraction of the final time.", ""]
    for table, keys in TOML_KEYS.items():
        out += [f"## [{table}]", "", "| key | type | default | unit | range | meaning |", "|---|---|---|---|---|---|"]
        for key, name in keys.items():
            unit, rng, default, meaning = KEYS[f"{table}.{key}"]
            f = by_field[name]
            row = [f"`{table}.{key}`", _type(f, f"{table}.{key}"), _default(f, default), unit, rng, meaning]
            out.append("| " + " | ".join(_cell(c) for c in row) + " |")
        out.append("")
    out += ["## [sweep]", "",
            "A sweep file is a scene plus a `[sweep]` table; every point of the grid is checked as a scene.",
            "", "| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    for key, (typ, default, rng, meaning) in SWEEP_KEYS.items():
        out.append("| " + " | ".join(_cell(c) for c in (f"`{key}`", typ, default, rng, meaning)) + " |")
    out += ["", "## [map]", "",
            "A map file is a scene plus a `[map]` table (no `[sweep]`): a coarse log grid in Bu, then bisection of",
            "every interval whose set of present classes changes.", "",
            "| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    for key, (typ, default, rng, meaning) in MAP_KEYS.items():
        out.append("| " + " | ".join(_cell(c) for c in (f"`{key}`", typ, default, rng, meaning)) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(render(), end="")
