"""Print the scorecards of `fingerexo reproduce` runs side by side as a Markdown table (for the README).

    python docs/scorecard_table.py results/reproduce_strapped results/reproduce_rocking
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(folders: list[str]) -> None:
    cards = [json.loads((Path(f) / "scorecard.json").read_text()) for f in folders]
    names = [Path(c["model"]).stem for c in cards]
    print("| § | finding | paper | " + " | ".join(f"{n}: ours | verdict" for n in names) + " |")
    print("|---|---|---|" + "---|---|" * len(cards))
    rows = [{f["key"]: f for f in c["findings"]} for c in cards]
    for finding in cards[0]["findings"]:
        cells = []
        for row in rows:
            f = row.get(finding["key"])
            cells += [f["ours"], f"**{f['verdict']}**"] if f else ["", ""]
        print(f"| {finding['section']} | {finding['finding']} | {finding['paper']} | " + " | ".join(cells) + " |")
    for name, card in zip(names, cards):
        counts: dict[str, int] = {}
        for f in card["findings"]:
            counts[f["verdict"]] = counts.get(f["verdict"], 0) + 1
        summary = ", ".join(f"{n} {v}" for v, n in counts.items())
        print(f"\n{name}: {summary}; {card['n_designs']} designs ({card['study']}), {card['wall_s']:.0f} s")


if __name__ == "__main__":
    main(sys.argv[1:])
