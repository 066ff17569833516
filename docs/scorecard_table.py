"""Print the scorecards of `fingerexo reproduce` runs side by side as a Markdown table (for the README),
or one ensemble scorecard (`fingerexo reproduce --ensemble`).

    python docs/scorecard_table.py results/reproduce_strapped results/reproduce_rocking
    python docs/scorecard_table.py results/reproduce_ensemble
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def cell(value) -> str:
    """A Markdown table cell: a '|' in the text (the paper's |d/dk3|) escaped so the row keeps its columns."""
    return str(value).replace("|", "\\|")


def ensemble_table(card: dict) -> None:
    """An ensemble scorecard (``reproduce --ensemble``): the central member's value, the range, holds in."""
    print("| § | finding | paper | ours (central member) | range over the members | holds in | verdict |")
    print("|---|---|---|---|---|---|---|")
    for f in card["findings"]:
        span = "" if f["ours_min"] is None or f["ours_min"] != f["ours_min"] else f"{f['ours_min']:.3g} .. {f['ours_max']:.3g}"
        print(f"| {f['section']} | {cell(f['finding'])} | {cell(f['paper'])} | {cell(f['ours_central'])} | {span} | "
              f"{f['holds_in']}/{f['ensemble_size']} | **{f['verdict']}** |")
    counts: dict[str, int] = {}
    for f in card["findings"]:
        counts[f["verdict"]] = counts.get(f["verdict"], 0) + 1
    summary = ", ".join(f"{n} {v}" for v, n in counts.items())
    print(f"\n{card['ensemble_size']} members (central: member {card['central_member']}): {summary}; "
          f"{card['study']}, {card['wall_s']:.0f} s")


def main(folders: list[str]) -> None:
    cards = [json.loads((Path(f) / "scorecard.json").read_text()) for f in folders]
    if len(cards) == 1 and "ensemble_size" in cards[0]:
        ensemble_table(cards[0])
        return
    names = [Path(c["model"]).stem for c in cards]
    print("| § | finding | paper | " + " | ".join(f"{n}: ours | verdict" for n in names) + " |")
    print("|---|---|---|" + "---|---|" * len(cards))
    rows = [{f["key"]: f for f in c["findings"]} for c in cards]
    for finding in cards[0]["findings"]:
        cells = []
        for row in rows:
            f = row.get(finding["key"])
            cells += [cell(f["ours"]), f"**{f['verdict']}**"] if f else ["", ""]
        print(f"| {finding['section']} | {cell(finding['finding'])} | {cell(finding['paper'])} | " + " | ".join(cells) + " |")
    for name, card in zip(names, cards):
        counts: dict[str, int] = {}
        for f in card["findings"]:
            counts[f["verdict"]] = counts.get(f["verdict"], 0) + 1
        summary = ", ".join(f"{n} {v}" for v, n in counts.items())
        print(f"\n{name}: {summary}; {card['n_designs']} designs ({card['study']}), {card['wall_s']:.0f} s")


if __name__ == "__main__":
    main(sys.argv[1:])
