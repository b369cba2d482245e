"""Checks of the CLI and Python call options that no scene field covers (one line each, exit 2):
``bench``'s counts, the ``device`` and ``progress`` arguments of ``api.run`` / ``run_to_store``, and
plot errors that must name the store."""
from __future__ import annotations

from .scene import SceneError

# bench option -> (smallest value, integer?)
BENCH_NUMBERS = {"--runs": (1, True), "--steps": (1, True), "--block-dim": (0, True),
                 "--predictor-extra": (0, True), "--max-gib": (None, False)}


def _values(argv: list, option: str) -> list[str]:
    """The values given to ``option`` in ``argv`` (``--opt a b`` and ``--opt=a``)."""
    out = []
    for i, a in enumerate(argv):
        if a == option:
            for v in argv[i + 1:]:
                if v.startswith("--"):
                    break
                out.append(v)
        elif a.startswith(option + "="):
            out.append(a.split("=", 1)[1])
    return out


def check_bench(argv: list) -> None:
    """Refuse bench counts out of range before the benchmark starts: --runs, --steps integers >= 1
    (--n: the engine's filament.n_segments rule), --block-dim, --predictor-extra >= 0, --max-gib > 0 (a value that is not a
    number is left to the argument parser's own one-line error)."""
    for opt, (lo, integer) in BENCH_NUMBERS.items():
        for v in _values(argv, opt):
            try:
                x = int(v) if integer else float(v)
            except ValueError:
                continue
            if (lo is not None and x < lo) or (lo is None and not x > 0):
                want = f">= {lo}" if lo is not None else "> 0"
                raise SceneError(f"bench {opt} must be {'integers' if integer else 'numbers'} {want}, got {v}")


def check_call(device, progress) -> None:
    """``device``: None, 'cpu' or 'cuda[:i]'; ``progress``: true or false (not a number)."""
    if device is not None and not isinstance(device, str):     # names: engine.pick_device's message
        raise SceneError(f"--device (device) must be None, 'cpu' or 'cuda[:i]', got {device!r}")
    if not isinstance(progress, bool):
        raise SceneError(f"progress must be True or False, got {progress!r}")


def name_the_path(err: BaseException, kind: str, path) -> BaseException:
    """A plot error whose message names ``path``: prefixed with "plot KIND PATH:" when it does not."""
    from .failures import environment_errno

    text = " ".join(str(err).split()) or type(err).__name__
    if str(path) in text or environment_errno(err) is not None:
        return err
    return SceneError(f"plot {kind} {path}: {text}")
