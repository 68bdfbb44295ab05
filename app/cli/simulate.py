"""``sparc simulate``: the paper's experiment, headless, with a CSV, two figures and a summary."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from app.cli.errors import fail
from app.domain import PAPER_CHILDREN, Condition, LearnerName, ProfileName, SupervisorKind

DEFAULT_PROFILES = [name.value for name in PAPER_CHILDREN]

#: Bounds of a run: a typo such as --steps 10**23 is refused, not started.
MAX_STEPS = 1_000_000
MAX_SEEDS = 10_000


def _writable_folder(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".sparc-write-probe"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise fail(f"cannot write to output folder {str(path)!r}: {exc.strerror or exc}") from None
    return path


ProfileOption = Annotated[
    list[str] | None,
    typer.Option(
        "--profile",
        "-p",
        help=f"Child profile: {', '.join(DEFAULT_PROFILES)}, or custom thresholds MOTIVATION,ENGAGEMENT "
        f"(e.g. 0.7,0.5). Repeat for several. Default: {', '.join(DEFAULT_PROFILES)}.",
    ),
]
LearnerOption = Annotated[str, typer.Option("--learner", "-l", help=f"{', '.join(LearnerName.values())}.")]
SeedsOption = Annotated[int, typer.Option(max=MAX_SEEDS, help="Seeds per profile (0, 1, ... seeds-1).")]
StepsOption = Annotated[int, typer.Option(max=MAX_STEPS, help="Steps per run.")]
ConditionOption = Annotated[str, typer.Option(help=f"{', '.join(Condition.values())}.")]
BaselineOption = Annotated[
    bool,
    typer.Option(help="Add the paper's baseline: random proposals, unsupervised, on the high child."),
]
OutOption = Annotated[Path, typer.Option("--out", "-o", help="Output folder.")]
JobsOption = Annotated[int | None, typer.Option(max=256, help="Worker processes (default: one per core).")]
DbOption = Annotated[
    str | None,
    typer.Option(
        help="Also store every run as an ended session in this database URL (e.g. sqlite:///data/sparc.db)."
    ),
]
PretrainedOption = Annotated[
    Path | None, typer.Option(help="Start every learner from a model saved by `sparc retrain`.")
]
SupervisorOption = Annotated[
    str,
    typer.Option(
        help="script: the paper's rule, at once; person: the rule at a person's pace, with a "
        "response time per proposal and errors near a threshold (docs/supervision.md)."
    ),
]
CountdownSOption = Annotated[
    float, typer.Option(help="--supervisor person: the window per proposal; a slower answer is a miss.")
]
ErrorPOption = Annotated[
    float, typer.Option(help="--supervisor person: probability of a slip to a random other action.")
]
ChangeAtOption = Annotated[
    int | None,
    typer.Option(min=1, max=MAX_STEPS, help="Step at which the child changes (with --change-to)."),
]
ChangeToOption = Annotated[
    str | None,
    typer.Option(
        help="The child it becomes at --change-at: high, asymmetric or low; the supervisor follows."
    ),
]
DynamicsOption = Annotated[
    str,
    typer.Option(help="The child's dynamics: default, volatile, coupled (docs/child-model.md)."),
]
DriftOption = Annotated[
    float | None,
    typer.Option(
        min=-1.0,
        max=1.0,
        help="The child's thresholds drift by this over the run (to 0.95 where they would pass 1); "
        "the supervisor follows them (docs/child-model.md).",
    ),
]
NoiseOption = Annotated[
    float,
    typer.Option(
        min=0.0,
        max=0.5,
        help="The learner sees the child's state plus Gaussian noise of this standard deviation; "
        "the supervisor judges the true state.",
    ),
]
QuietOption = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]


def simulate(
    profile: ProfileOption = None,
    learner: LearnerOption = LearnerName.SPARC.value,
    seeds: SeedsOption = 20,
    steps: StepsOption = 1000,
    condition: ConditionOption = Condition.SUPERVISED.value,
    baseline: BaselineOption = True,
    out: OutOption = Path("results"),
    jobs: JobsOption = None,
    db: DbOption = None,
    pretrained: PretrainedOption = None,
    supervisor: SupervisorOption = "script",
    countdown_s: CountdownSOption = 3.0,
    error_p: ErrorPOption = 0.0,
    change_at: ChangeAtOption = None,
    change_to: ChangeToOption = None,
    dynamics: DynamicsOption = "default",
    drift: DriftOption = None,
    noise: NoiseOption = 0.0,
    quiet: QuietOption = False,
) -> None:
    """Run the paper's experiment and write results.csv, figure5.png, figure4.png and summary.md."""
    from app.experiment import build_specs, parse_profile
    from app.store.errors import StoreError

    state = _pretrained_state(pretrained, learner)
    try:
        profiles = [parse_profile(p) for p in (profile or DEFAULT_PROFILES)]
        specs = build_specs(
            profiles,
            learner,
            seeds,
            steps,
            condition,
            baseline=baseline,
            learner_state=state,
            person=_person(supervisor, countdown_s, error_p),
            change=_change(change_at, change_to),
            dynamics=dynamics,
            drift=drift,
            noise=noise,
        )
    except ValueError as exc:
        raise fail(str(exc)) from None
    if jobs is not None and jobs <= 0:
        raise fail(f"jobs must be positive, got {jobs}")
    folder = _writable_folder(out)
    store = _open_store(db) if db is not None else None
    try:
        shown = str(pretrained) if pretrained else None
        _run_and_report(specs, folder, jobs=jobs, quiet=quiet, store=store, pretrained=shown)
    except StoreError as exc:
        raise fail(str(exc)) from None
    finally:
        if store is not None:
            store.close()


def _pretrained_state(pretrained: Path | None, learner: str):
    """The state of the model saved by ``sparc retrain`` (``None`` without one); checked."""
    if pretrained is None:
        return None
    from app.sessions.model_files import load_model
    from app.store.errors import StoreError

    try:
        name, _config, state, _meta = load_model(pretrained)
    except StoreError as exc:
        raise fail(str(exc)) from None
    if name != learner:
        raise fail(f"the model {str(pretrained)!r} is a {name!r} learner; pass --learner {name}")
    return state


def _change(at: int | None, to: str | None):
    """The change of profile of ``--change-at`` and ``--change-to`` (both or neither)."""
    if at is None and to is None:
        return None
    if at is None or to is None:
        raise ValueError("--change-at and --change-to go together: give both or neither")
    from app.sim import ProfileChange, get_profile

    return ProfileChange(at, get_profile(to))


def _person(kind: str, countdown_s: float, error_p: float) -> dict[str, float] | None:
    """The person-like supervisor's settings (checked), or ``None`` for the scripted rule."""
    from app.domain import COUNTDOWN_MAX_S, COUNTDOWN_MIN_S

    if kind not in ("script", "person"):
        raise ValueError(f"unknown supervisor {kind!r}: expected script or person")
    if kind == "script":
        return None
    if not COUNTDOWN_MIN_S <= countdown_s <= COUNTDOWN_MAX_S:
        raise ValueError(
            f"--countdown-s must be in [{COUNTDOWN_MIN_S}, {COUNTDOWN_MAX_S}] s, got {countdown_s}"
        )
    if not 0.0 <= error_p <= 1.0:
        raise ValueError(f"--error-p must be a probability in [0, 1], got {error_p}")
    return {"window_s": countdown_s, "error_p": error_p}


def _open_store(url: str):
    from app.store import Store, StoreError, open_database

    try:
        database = open_database(url)
        database.upgrade()
    except StoreError as exc:
        raise fail(str(exc)) from None
    return Store(database)


def _persist(store, result, pretrained: str | None) -> None:
    """One run as an ended session: the same settings and seed rebuild it exactly."""
    from dataclasses import replace

    from app.domain import SessionSpec
    from app.live.session import proposal_id_for
    from app.sessions.coaching import expert_action

    s = result.spec
    named = s.profile.name in PAPER_CHILDREN
    spec = SessionSpec(
        name=f"simulate {s.label} seed {s.seed}",
        profile=s.profile.name if named else ProfileName.CUSTOM,
        motivation_threshold=s.profile.motivation_threshold,
        engagement_threshold=s.profile.engagement_threshold,
        learner=s.learner,
        seed=s.seed,
        countdown_s=None if s.person is None else s.person["window_s"],
        condition=s.condition,
        supervisor_kind=SupervisorKind.SCRIPT,
        pretrained=pretrained if s.learner_state is not None else None,
        change_at=None if s.change is None else s.change.at,
        change_to=None if s.change is None else s.change.to.name,
        drift=s.drift,
        drift_steps=s.steps,
        observation_noise=s.noise,
    )
    info = store.create_session(spec)
    records = [replace(r, proposal_id=proposal_id_for(info.id, r.step)) for r in result.records]
    store.append_steps(info.id, records, [expert_action(r.state, info.spec) for r in records])
    store.set_status(info.id, "ended")


def _run_and_report(
    specs, folder: Path, *, jobs: int | None, quiet: bool, store=None, pretrained=None
) -> None:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from app.experiment import run_many, summarise, write_csv
    from app.figures import figure4, figure5

    console = Console(stderr=True)
    started = time.perf_counter()
    with Progress(
        TextColumn("[bold]simulating[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("runs"),
        TimeRemainingColumn(),
        console=console,
        disable=quiet,
        transient=False,
    ) as progress:
        task = progress.add_task("runs", total=len(specs))

        def on_result(result) -> None:
            if store is not None:
                _persist(store, result, pretrained)
            progress.advance(task)

        results = run_many(specs, jobs=jobs, on_result=on_result)
    elapsed = time.perf_counter() - started

    csv_path = folder / "results.csv"
    write_csv(results, csv_path)
    fig5 = figure5(results, folder / "figure5.png")
    fig4 = figure4(results[0], folder / "figure4.png")
    rows = summarise(results)
    table = summary_markdown(rows)
    (folder / "summary.md").write_text(table + "\n")

    total_steps = sum(len(r.records) for r in results)
    typer.echo(table)
    typer.echo(
        f"\n{len(results)} runs, {total_steps:,} steps in {elapsed:.1f} s "
        f"({total_steps / max(elapsed, 1e-9):,.0f} steps/s)"
    )
    typer.echo(f"wrote {csv_path}, {fig5}, {fig4}, {folder / 'summary.md'}")
    if store is not None:
        typer.echo(f"stored {len(results)} sessions in {store.db}")


def summary_markdown(rows) -> str:
    """The summary as a Markdown table (printed and written beside the data)."""
    lines = [
        "| condition | profile | learner | runs | interventions (mean ± sd) | rate, first 100 | "
        "rate, last 200 | performance start → end |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        condition, profile, learner = r.label.split("/")
        lines.append(
            f"| {condition} | {profile} | {learner} | {r.runs} | "
            f"{r.interventions_mean:.1f} ± {r.interventions_std:.1f} | {100 * r.rate_first_100:.1f} % | "
            f"{100 * r.rate_last_200:.2f} % | {r.performance_start:.2f} → {r.performance_end:.2f} |"
        )
    return "\n".join(lines)


def register(cli: typer.Typer) -> None:
    """Add ``simulate`` to the CLI."""
    cli.command("simulate")(simulate)
