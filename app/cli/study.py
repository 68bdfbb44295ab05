"""``sparc study simulate | create``: a study file simulated with virtual participants, or created.

``simulate`` runs the study headless (``app.studies.simulate``), prints the table per condition,
the paired tests and how many participants give the chosen power on the intervention ratio, and
with ``--out`` writes the same results as a real study's export (CSV, Parquet, JSON, the
``datapackage.json`` codebook and the figure). ``create`` stores the study for real participants.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli.db import DbOption, open_store
from app.cli.errors import fail
from app.cli.users import add_group
from app.studies.design import MAX_PARTICIPANTS

if TYPE_CHECKING:
    from app.store import Store
    from app.studies.design import StudyDesign
    from app.studies.results import StudyResults

StudyFile = Annotated[Path, typer.Argument(help="the study file (TOML; docs/studies.md)")]


def _design(path: Path) -> StudyDesign:
    from app.studies.design import StudyError, load

    try:
        design = load(path)  # every condition's session settings are checked by its spec
    except StudyError as exc:
        raise fail(str(exc)) from None
    return design


def _f(value: float | None, digits: int = 3) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _report(results: StudyResults, target: float) -> None:
    from app.studies.analysis import MEASURES
    from app.studies.simulate import power_answers

    summary = results.summary()
    shown = ("intervention_ratio", "agreement", "final_performance", "median_response_ms", "time_to_finish_s")
    print("| measure | " + " | ".join(results.conditions) + " |")
    print("|---|" + "---|" * len(results.conditions))
    for m in shown:
        cells = [f"{_f(summary[c][m]['mean'])} ± {_f(summary[c][m]['sd'])}" for c in results.conditions]
        print(f"| {MEASURES[m]} | " + " | ".join(cells) + " |")
    print()
    print("| measure | a − b | n | mean difference [95 % CI] | t | p (t) | p (Wilcoxon) | d_z |")
    print("|---|---|---|---|---|---|---|---|")
    for c in results.comparisons():
        if c.measure == "tlx":
            continue  # virtual participants answer no questionnaire
        ci = f"{_f(c.mean_difference)} [{_f(c.ci95[0])}, {_f(c.ci95[1])}]"
        print(
            f"| {c.measure} | {c.a} − {c.b} | {c.n} | {ci} | {_f(c.t, 2)} | {c.p_t:.2g} | "
            f"{c.p_wilcoxon:.2g} | {_f(c.d_z, 2)} |"
        )
    print()
    for p in power_answers(results, target=target):
        needed = f"{p.needed} participants" if p.needed is not None else "more than 200 participants"
        print(f"{round(100 * target)} % power on the intervention ratio, {p.a} vs {p.b}: {needed}")


def _write(results: StudyResults, out: Path) -> None:
    from app.studies.figure import study_figure
    from app.studies.results import datapackage, results_bytes

    try:
        out.mkdir(parents=True, exist_ok=True)
        for fmt in ("csv", "parquet"):
            (out / f"results.{fmt}").write_bytes(results_bytes(results, fmt))
        (out / "results.json").write_text(json.dumps(results.as_json(), indent=1))
        (out / "datapackage.json").write_text(
            json.dumps(datapackage(results, "results.csv", "csv"), indent=2)
        )
        study_figure(results, out / "figure.png")
    except OSError as exc:
        raise fail(f"cannot write to output folder {str(out)!r}: {exc.strerror or exc}") from None
    print(f"wrote {out}/results.csv, results.parquet, results.json, datapackage.json, figure.png")


def simulate(
    study: StudyFile,
    participants: Annotated[
        int | None,
        typer.Option(help="virtual participants (default: the study file's)", min=2, max=MAX_PARTICIPANTS),
    ] = None,
    seed: Annotated[int, typer.Option(help="seeds the participants' skills and sessions", min=0)] = 0,
    power: Annotated[
        float, typer.Option(help="the power to reach on the intervention ratio", min=0.5, max=0.99)
    ] = 0.8,
    out: Annotated[Path | None, typer.Option(help="write the results, codebook and figure here")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Run the study with virtual participants; print the results and the participants needed."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from app.studies.simulate import simulate as run

    design = _design(study)
    n = participants or design.participants
    if n < 2:
        raise fail("a simulated study needs at least 2 participants (the paired tests need two)")
    with Progress(
        TextColumn("[bold]simulating[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("sessions"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        disable=quiet,
    ) as progress:
        task = progress.add_task("sessions", total=n * len(design.conditions))
        results = run(design, n, seed=seed, progress=lambda: progress.advance(task))
    print(f"{design.name}: {n} virtual participants, seed {seed}\n")
    _report(results, power)
    if out is not None:
        _write(results, out)


def creator(store: Store, username: str | None) -> str:
    """Who creates a study from the command line: ``--as USER`` (a researcher or an admin), or
    else the only admin; an error that says what to do when neither is possible."""
    from app.domain import GRANTS, Permission, Role

    if username is not None:
        user = store.accounts.user(username)
        if user is None:
            raise fail(f"--as: no user named {username!r} (sparc users list shows who there is)")
        if Permission.READ_ALL not in GRANTS[user.role]:
            raise fail(f"--as: {username!r} is a {user.role}; a study is created by a researcher or an admin")
        return user.username
    admins = [u.username for u in store.accounts.users() if u.role is Role.ADMIN]
    if len(admins) == 1:
        return admins[0]
    if not admins:
        raise fail("no admin yet to create the study: say who does with --as USER (a researcher or an admin)")
    raise fail(f"{len(admins)} admins ({', '.join(admins)}): say which one creates the study with --as USER")


def create(
    study: StudyFile,
    as_: Annotated[
        str | None,
        typer.Option("--as", help="who creates it: a researcher or an admin (default: the only admin)"),
    ] = None,
    db: DbOption = None,
) -> None:
    """Create the study in the database for real participants; prints its id."""
    import tomllib

    from app.store import StoreError

    design = _design(study)
    data = tomllib.loads(study.read_text(encoding="utf-8"))
    store = open_store(db, create=True)
    try:
        made = store.studies.add_study(design.name, design.protocol, data, creator(store, as_))
    except StoreError as exc:
        raise fail(str(exc)) from None
    finally:
        store.close()
    size = f"{len(design.conditions)} conditions, {design.participants} participants"
    print(f"created study {made.id}: {design.name!r}, {size}")
    print(f"created by {made.created_by}; enrol participants and follow them at /studies/{made.id}")


def register(cli: typer.Typer) -> None:
    """Add ``sparc study``."""
    add_group(
        cli,
        "study",
        "Studies: simulate one, or create it for participants.",
        {"simulate": simulate, "create": create},
    )
