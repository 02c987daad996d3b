"""The ``linkacq`` command line.

Every scenario flag is generated from the parameter declarations in
:mod:`linkacq.scenario`; each sub-command lives in its own module under
:mod:`linkacq.commands` and registers itself through ``register(subparsers)``.

Precedence of scenario values: defaults < ``--preset`` < ``--scenario FILE`` < explicit flags.
Errors print one line on stderr (``linkacq: error: ...``) and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import pathlib
import re
import sys
from typing import Any, Callable, Sequence

import numpy as np
import param

from .scenario import (ACQUISITION_TIME_PARAMETERS, Choice, Count, Quantity, Scenario,
                       ScenarioError, parameter_names)

__all__ = ["CLIError", "add_scenario_arguments", "emit", "int_arg", "main", "scenario_from_args"]

#: Sub-command modules, in the order they appear in ``linkacq --help``.
COMMAND_MODULES = ["analytic", "acqtime", "design", "mc", "sweep", "figures", "serve"]


class CLIError(Exception):
    """A user error on the command line: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise CLIError(f"{self.prog}: {message}")


def int_arg(name: str, minimum: int = 0, maximum: int | None = None):
    """An argparse type: an integer >= ``minimum`` (and <= ``maximum``), refused with a message
    naming the flag and the allowed range."""
    allowed = f">= {minimum}" if maximum is None else f"{minimum}–{maximum}"

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {text!r} is not an integer: allowed "
                                             f"{allowed}") from None
        if v < minimum or (maximum is not None and v > maximum):
            raise argparse.ArgumentTypeError(f"{name} = {v} is out of range: must be {allowed}")
        return v

    return parse


#: What an empty flag value ("", "none", "auto") of an optional quantity gives: its
#: documented empty meaning (None), overriding a preset or a scenario file.
EMPTY = object()


def _quantity_arg(flag: str, p) -> Callable[[str], Any]:
    """An argparse type for a Quantity: a number, or empty/none/auto where the parameter may be
    empty (``beam_waist`` …); anything else is refused naming the flag, unit and range."""
    from .scenario import _range_text

    unit = getattr(p, "unit", "")
    allowed = _range_text(p.bounds or (None, None), p.inclusive_bounds, unit)

    def parse(text: str):
        t = text.strip()
        if t.lower() in ("", "none", "auto"):
            if p.allow_None:
                return EMPTY
            raise argparse.ArgumentTypeError(
                f"{flag} = {text!r} is empty: give {p.name}{' in ' + unit if unit else ''}, "
                f"allowed {allowed}")
        try:
            return float(t)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{flag} = {text!r} is not a number: {p.name}{' in ' + unit if unit else ''}, "
                f"allowed {allowed}") from None

    return parse


def add_scenario_arguments(parser: argparse.ArgumentParser, *, exclude: Sequence[str] = (),
                           acquisition_time: bool = False) -> None:
    """Add ``--preset``, ``--scenario``, ``--psd-file`` and one flag per scenario parameter
    (those of the acquisition time, ``--rescan`` …, only with ``acquisition_time``: no other
    command uses them)."""
    if not acquisition_time:
        exclude = (*exclude, *ACQUISITION_TIME_PARAMETERS)
    g = parser.add_argument_group("scenario (units as in docs/conventions.md)")
    g.add_argument("--preset", help="start from a preset: " + ", ".join(_preset_names()))
    g.add_argument("--scenario", metavar="FILE",
                   help="JSON file of scenario parameters (diff from defaults, as exported by "
                        "the dashboard); flags override it")
    g.add_argument("--psd-file", metavar="CSV",
                   help="tabulated jitter PSD: CSV of f [Hz], PSD [µrad²/Hz] (sets --psd table)")
    for name in parameter_names():
        p = Scenario.param[name]
        flag = getattr(p, "cli", None)
        if not flag or name in exclude:
            continue
        unit = getattr(p, "unit", "")
        # argparse %-formats help texts: a literal % in a doc ("0.27 %") broke every --help
        doc = _first_sentence(p.doc or "").replace("%", "%%")
        if isinstance(p, Choice):
            kind = int if all(isinstance(o, int) for o in p.objects) else str
            g.add_argument(flag, dest=name, type=kind, choices=p.objects, default=None,
                           help=f"{doc} (default {p.default})")
        elif isinstance(p, Count):
            lo, hi = p.bounds if p.bounds else (0, None)
            g.add_argument(flag, dest=name, type=int_arg(flag, lo, hi),
                           default=None, help=f"{doc} (default {p.default})")
        elif isinstance(p, Quantity):
            g.add_argument(flag, dest=name, type=_quantity_arg(flag, p), default=None,
                           metavar=unit or "X",
                           help=f"{doc} [{unit}] (default {p.default})" if unit else doc)
    from . import cost

    cost.add_arguments(parser)


def _first_sentence(doc: str) -> str:
    """The first sentence of a parameter's doc: up to a full stop before a capital ("Sec. 2",
    "Eq. 5" do not end it)."""
    return re.split(r"\.\s+(?=[A-Z])", doc, maxsplit=1)[0]


def _preset_names():
    from .scenario import PRESETS

    return list(PRESETS)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario the flags describe (validated; raises ScenarioError)."""
    from . import cost, spectra
    from .scenario import PRESETS, _preset_key
    from .scenario import not_applicable, parse_spec

    for flag, dest in (("--preset", "preset"), ("--scenario", "scenario"),
                       ("--psd-file", "psd_file")):
        v = getattr(args, dest, None)
        if v is not None and not str(v).strip():
            raise CLIError(f"{flag} = {v!r} is empty: give a "
                           + ("preset name" if dest == "preset" else "file path"))
    cost.apply_arguments(args)  # --max-memory-mb / --max-work, before anything is computed
    values: dict[str, Any] = {}
    if getattr(args, "preset", None):
        values.update(PRESETS[_preset_key(args.preset)])
    if getattr(args, "scenario", None):
        try:
            with open(args.scenario, encoding="utf-8-sig") as fh:
                text = fh.read()
        except FileNotFoundError:
            raise CLIError(f"--scenario {args.scenario}: file not found") from None
        except OSError as exc:
            raise CLIError(f"--scenario {args.scenario}: cannot read ({exc.strerror})") from None
        except UnicodeDecodeError:
            raise CLIError(f"--scenario {args.scenario}: not a UTF-8 text file (a JSON object "
                           "{name: value} expected)") from None
        try:
            raw = parse_spec(text)
            from_file = Scenario.from_spec(raw)  # validates on its own first
        except ScenarioError as exc:
            raise CLIError(f"--scenario {args.scenario}: {exc}") from None
        if "preset" in raw:
            values = dict(PRESETS[_preset_key(raw["preset"])])
        # every key present overrides the preset, also one equal to the default
        values.update({k: getattr(from_file, k) for k in raw if k != "preset"})
    if getattr(args, "psd_file", None):
        shape = getattr(args, "psd_shape", None)
        if shape not in (None, "table"):
            raise CLIError(f"--psd-file {args.psd_file} and --psd {shape} conflict: a PSD "
                           "file is a tabulated spectrum (--psd table, or leave --psd out)")
        if not os.path.isfile(args.psd_file):
            what = "is a directory, not a file" if os.path.isdir(args.psd_file) else "file not found"
            raise CLIError(f"--psd-file {args.psd_file}: {what}")
        try:
            table = spectra.load_psd_csv(pathlib.Path(args.psd_file), sided="one")
        except OSError as exc:
            raise CLIError(f"--psd-file {args.psd_file}: cannot read ({exc.strerror})") from None
        except UnicodeDecodeError:
            raise CLIError(f"--psd-file {args.psd_file}: not a UTF-8 text file (CSV of f [Hz], "
                           "PSD [µrad²/Hz] expected)") from None
        except ValueError as exc:
            msg = str(exc)
            prefix = f"{args.psd_file}: "
            raise CLIError(f"--psd-file {args.psd_file}: "
                           f"{msg[len(prefix):] if msg.startswith(prefix) else msg}") from None
        values["psd_shape"] = "table"
        # the table keeps the file's values; the scenario's `sided` says how to read them
        values["psd_table"] = [[float(f), float(p)] for f, p in zip(table.f, table.psd_table)]
    given = {}
    for name in parameter_names():
        v = getattr(args, name, None)
        if v is not None:
            given[name] = v
            values[name] = None if v is EMPTY else v
    sc = Scenario(**values)
    unused = not_applicable(sc)
    for name, v in given.items():
        if name in unused:
            p = Scenario.param[name]
            unit = getattr(p, "unit", "")
            shown = f"{v:g} {unit}".rstrip() if isinstance(v, float) else repr(v)
            raise CLIError(f"{p.cli} = {shown} does not apply: {unused[name]}")
    return sc


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def emit(result: dict, args: argparse.Namespace, text: str | None = None,
         note: Callable[[str, Any], str | None] | None = None) -> None:
    """Print `result` as one JSON object (``--json``) or as readable text; ``note(key, value)``:
    a text to print instead of the value, or None."""
    if getattr(args, "json", False):
        json.dump(_jsonable(result), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        if text is None:
            text = "\n".join(f"{k:>24s}: {(note and note(k, v)) or _human(v)}"
                              for k, v in result.items())
        print(text)


def _human(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return ", ".join(_human(x) for x in v)
    return str(v)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="linkacq",
                     description="Acquisition failure probability of scanned optical links "
                                 "(Hechenblaikner, Appl. Opt. 2022).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod_name in COMMAND_MODULES:
        module = importlib.import_module(f"{__package__}.commands.{mod_name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return int(args.func(args) or 0)
    except CLIError as exc:
        print(f"linkacq: error: {exc}", file=sys.stderr)
        return 2
    except ScenarioError as exc:
        print(f"linkacq: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("linkacq: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`linkacq … | head`): not an error of ours
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 -- so the exit flush is quiet
        except OSError:
            pass
        return 0


if __name__ == "__main__":  # pragma: no cover
    # run the package's copy of this module, so that its CLIError is the one commands raise
    from linkacq.cli import main as _main

    sys.exit(_main())
