"""``sparc report SESSION_ID``: a stored session's scorecard against the expert, and its policy map."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli.db import DbOption, open_store
from app.cli.errors import fail

if TYPE_CHECKING:
    from app.sessions.coaching import Scorecard

OutOption = Annotated[Path | None, typer.Option("--out", "-o", help="Folder (default: reports/SESSION_ID).")]


def report(
    session_id: Annotated[str, typer.Argument(help="The session's id.")],
    out: OutOption = None,
    db: DbOption = None,
) -> None:
    """Write scorecard.md and policy-map.png for SESSION_ID and print the scorecard."""
    from app.figures import policy_map
    from app.sessions.build import resume_interaction
    from app.sessions.coaching import coach, session_scorecard
    from app.store import StoreError

    folder = out or Path("reports") / session_id
    store = open_store(db)
    try:
        info = store.get_session(session_id)
        card = session_scorecard(store, session_id)
        coached = coach(store.steps(session_id), info.spec)
        learner = resume_interaction(store, session_id).learner
        folder.mkdir(parents=True, exist_ok=True)
        figure = policy_map(coached, info.spec, learner, folder / "policy-map.png")
        text = scorecard_markdown(info.name, card)
        (folder / "scorecard.md").write_text(text + "\n")
    except StoreError as err:
        raise fail(str(err)) from None
    except OSError as err:
        raise fail(f"cannot write the report to {str(folder)!r}: {err.strerror or err}") from None
    finally:
        store.close()
    typer.echo(text)
    typer.echo(f"\nwrote {folder / 'scorecard.md'} and {figure}")


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f} %"


def scorecard_markdown(name: str, card: Scorecard) -> str:
    """The scorecard as Markdown (printed and written beside the map)."""
    lines = [
        f"# Scorecard: {name}",
        "",
        f"*{card.note[0].upper()}{card.note[1:]}.*",
        "",
        "| | |",
        "|---|---:|",
        f"| steps | {card.steps} |",
        f"| agreement with the expert | {_pct(card.agreement)} |",
        f"| in the first 100 steps | {_pct(card.agreement_early)} |",
        f"| after them | {_pct(card.agreement_late)} |",
    ]
    for kind, steps in card.errors.items():
        shown = ", ".join(str(s) for s in steps[:12]) + (" …" if len(steps) > 12 else "")
        lines.append(
            f"| {kind.value.replace('_', ' ')} | {len(steps)}{' (steps ' + shown + ')' if steps else ''} |"
        )
    for label, timing in (("accepts", card.accepted), ("overrides", card.overridden)):
        if timing.median_ms is not None and timing.p90_ms is not None:
            times = f"{timing.median_ms:.0f} / {timing.p90_ms:.0f} ms"
            lines.append(f"| response time, {label} (median / 90th pct) | {times} |")
    if card.final_performance is not None:
        expert = card.expert_final_performance
        lines.append(
            f"| child's final performance (the expert, same child and seed) | {card.final_performance:.2f}"
            f"{f' ({expert:.2f})' if expert is not None else ''} |"
        )
    if card.robot_agreement is not None:
        lines.append(f"| the robot's final policy agrees with the expert | {_pct(card.robot_agreement)} |")
    lines += ["", *(f"{item.words} (steps {', '.join(map(str, item.steps))})." for item in card.left_out)]
    return "\n".join(lines).rstrip()


def register(cli: typer.Typer) -> None:
    """Add ``sparc report``."""
    cli.command("report")(report)
