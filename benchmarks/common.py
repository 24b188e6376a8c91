"""Shared benchmark helpers: timing with compile separated, result files naming the hardware."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from walkerjax.bench import RECIPE, compile_and_time  # noqa: E402,F401  (re-exported for the scripts)
from walkerjax.config_io import apply_overrides  # noqa: E402
from walkerjax.reporting import run_info  # noqa: E402


def out_dir() -> Path:
    d = Path(os.environ.get("OUT", "benchmarks/results"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def device_tag() -> str:
    info = run_info()
    return info["device"].replace(" ", "_").replace("/", "_")


def write(name: str, payload: dict) -> Path:
    payload = dict(payload, run_info=run_info())
    path = out_dir() / f"{name}.json"
    path.write_text(json.dumps(payload, indent=2, default=float))
    print(f"wrote {path}", flush=True)
    return path


def table(title: str, header: list[str], rows: list[list]) -> None:
    widths = [max(len(str(h)), *(len(_fmt(r[i])) for r in rows)) for i, h in enumerate(header)]
    print(f"\n{title}")
    print("  ".join(str(h).rjust(w) for h, w in zip(header, widths)))
    for r in rows:
        print("  ".join(_fmt(v).rjust(w) for v, w in zip(r, widths)), flush=True)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:,.0f}" if abs(v) >= 100 else f"{v:.3g}"
    return str(v)


def add_recipe_args(parser) -> None:
    """``--env`` and ``--set FIELD=VALUE ...``: the env and the changes to walkerjax bench's PPO
    recipe (:data:`walkerjax.bench.RECIPE`) that a profiling script runs."""
    parser.add_argument("--env", default="passive_walker")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="recipe fields (default: tiny networks, 4 epochs x 8 minibatches)")


def recipe(args, **fields):
    """The bench's recipe on ``args.env`` with ``fields``, then ``args.set``, validated."""
    return apply_overrides(RECIPE.replace(env=args.env, **fields), args.set).validate()
