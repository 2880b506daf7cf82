"""The core's sub-commands of ``lipro``: run, plugins, params, profiles, settings, stop.

Each ``cmd_NAME(args) -> exit status`` raises LiproError for what a person can fix;
``lipro_core.cli`` builds the parser and turns errors into one line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Mapping
from typing import Any

from lipro_core.errors import LiproError
from lipro_core.output import _fmt_value, print_summary, table


def cmd_run(args: argparse.Namespace) -> int:
    from lipro_core import runner
    from lipro_core.cli import job_options as _job_options
    from lipro_core.progress import auto_progress

    quiet, verbose = getattr(args, "quiet", False), getattr(args, "verbose", False)
    options = _job_options(args)
    try:
        summary = runner.run(
            args.model,
            args.tech,
            **options,
            port=args.port,
            output=args.output,
            layers=args.layers,
            progress=auto_progress(quiet, verbose),
            resume_from=args.resume_from,
        )
    except LiproError as exc:
        resume = getattr(exc, "resume_from", None)
        if resume is None or args.port is None:
            raise
        from lipro_core import jobrecord

        path = jobrecord.write(
            args.model,
            technology=args.tech,
            params=options["params"],
            profile=options["profile"],
            overrides=list(options["overrides"]),
            port=args.port,
            resume_from=resume,
        )
        raise runner._restated(exc, f"{exc}; or resume with: lipro resume {path}") from exc
    if not quiet:
        print_summary(summary)
    return 0


def cmd_resume(args: argparse.Namespace) -> int:
    """``lipro resume FILE``: continue a stopped job from its record, exactly as it was."""
    import types

    from lipro_core import jobrecord

    record = jobrecord.read(args.record, force=args.force)
    again = types.SimpleNamespace(
        quiet=getattr(args, "quiet", False),
        verbose=getattr(args, "verbose", False),
        model=record["model"],
        tech=record["technology"],
        define=[f"{k}={v}" for k, v in (record.get("params") or {}).items()],
        profile=record.get("profile"),
        set=list(record.get("overrides") or []),
        port=args.port or record["port"],
        output=None,
        layers=None,
        resume_from=int(record["resume_from"]),
    )
    return cmd_run(again)


def cmd_plugins(args: argparse.Namespace) -> int:
    from lipro_core import plugins

    regs = plugins.registrations()
    rows = [
        (
            r.technology.name,
            r.origin.plugin,
            r.origin.version,
            r.origin.distribution,
            r.technology.description,
        )
        for r in regs
    ]
    table(rows, ("technology", "plugin", "version", "origin", "description"))
    sinks = plugins.sinks()
    origins = plugins.sink_origins()
    print()
    table(
        [
            (
                name,
                " ".join(s.suffixes) or "(--port)",
                origins[name].plugin,
                s.fit(),
                s.description,
            )
            for name, s in sinks.items()
        ],
        ("sink", "suffixes", "plugin", "for", "description"),
    )
    broken = plugins.problems()
    if broken:
        print()
        for name, why in sorted(broken.items()):
            print(f"broken plugin {name}: {why}")
    return 0


def _as_dict(item: Any) -> dict:
    if hasattr(item, "to_dict"):
        return dict(item.to_dict())
    if dataclasses.is_dataclass(item) and not isinstance(item, type):
        return dataclasses.asdict(item)
    return dict(item) if isinstance(item, Mapping) else dict(vars(item))


def cmd_params(args: argparse.Namespace) -> int:
    from lipro_core import model

    found = list(model.describe_params(args.model))
    if args.json:
        print(json.dumps([_as_dict(p) for p in found], indent=2, default=str))
        return 0
    if not found:
        print(f"{args.model} has no parameters")
        return 0
    rows = []
    dicts = [_as_dict(p) for p in found]
    extra = [k for k in ("step", "unit", "group") if any(d.get(k) for d in dicts)]
    for p, d in zip(found, dicts, strict=True):
        valid = p.range_text() if hasattr(p, "range_text") else ""
        more = [_fmt_value(d[k]) if d.get(k) is not None else "" for k in extra]
        rows.append(
            (d.get("name"), d.get("type"), _fmt_value(d.get("default")), valid, *more,
             d.get("help", ""))
        )  # fmt: skip
    table(rows, ("name", "type", "default", "valid", *extra, "help"))
    return 0


def cmd_profiles(args: argparse.Namespace) -> int:
    from lipro_core import plugins, profiles

    if args.tech is not None:
        plugins.technology(args.tech)  # an unknown name is an error, not an empty table
    rows = [
        (p.name, p.technology, p.description)
        for p in profiles.bundled()
        if args.tech is None or p.technology == args.tech
    ]
    table(rows, ("profile", "technology", "description"))
    return 0


def cmd_settings(args: argparse.Namespace) -> int:
    from lipro_core import plugins, profiles

    tech = plugins.technology(args.tech)
    schema = profiles.schema_for(tech)
    used = args.profile if args.profile is not None else tech.default_profile
    show = used is not None or args.set
    values = profiles.resolve(tech, args.profile, args.set) if show else None
    if args.json:
        data = [dict(dataclasses.asdict(s), range=s.range_text()) for s in schema.values()]
        if values is not None:
            for d in data:
                d["value"] = values[d["name"]]
        print(json.dumps(data, indent=2, default=str))
        return 0
    rows = []
    for s in schema.values():
        row = [s.name, s.type, s.unit, _fmt_value(s.default)]
        if values is not None:
            row.append(_fmt_value(values[s.name]))
        rows.append((*row, s.range_text(), s.help))
    head = ["name", "type", "unit", "default"] + (["value"] if values is not None else [])
    if used is not None and not getattr(args, "quiet", False):
        how = "given with --profile" if args.profile is not None else "the default"
        more = " and --set" if args.set else ""
        print(f"value column: profile {used} ({how}, as `lipro run` uses it){more}\n")
    table(rows, (*head, "range", "help"))
    return 0


def cmd_stop(args: argparse.Namespace) -> int:
    from lipro_core.printer import emergency_stop

    emergency_stop(args.port)
    if not getattr(args, "quiet", False):
        print(f"sent M112 (emergency stop) to {args.port}")
    return 0
