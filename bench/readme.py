"""The speed table of README.md and docs/generated/speed.md, from `bench/realtime.py`'s measurement.

    python bench/readme.py [--repeat 5]                rewrite the table in both files
    python bench/readme.py --check [--factor 2]        exit 1 when the table has drifted

The table sits between the markers `START` and `END` of README.md; docs/generated/speed.md is
the same table alone (the benchmarks page includes it), and tests/test_docs.py checks the two agree. ``--check`` reruns the
measurement and compares it with the table: the right-hand-side evaluations exactly (the
integration is deterministic), the real-time factors and the speed-ups within ``--factor``
either way. Wall times vary with the machine and its load: on the README's 2-core machine a run
at load average 0.9 came within 1.4x of the table's figures, one beside other jobs 2.3x slower;
check on an idle machine.
"""
import argparse
import math
import re
import sys
from pathlib import Path

import twin
from realtime import measure, pin_one_core  # bench/ is on sys.path when this file is run

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SPEED = ROOT / "docs" / "generated" / "speed.md"
START = "<!-- bench/readme.py: speed table (rewritten by `python bench/readme.py`) -->"
END = "<!-- end of bench/readme.py's speed table -->"
COLUMNS = ("drive", "kernel", "wall time", "real-time factor", "rhs evaluations", "µs per evaluation",
           "speed-up")


def table_rows(rows, t_end):
    """The README's cells (text) of measured `rows` (`realtime.measure`) over `t_end` [s]."""
    cells, python_wall = [], {}
    for row in rows:
        wall = row["wall_s"]
        if row["kernel"] == "python":
            python_wall[row["drive"]] = wall
        speedup = f"{python_wall[row['drive']] / wall:.1f}×" if row["kernel"] == "compiled" else ""
        cells.append((row["drive"], row["kernel"], f"{wall:.3f} s", f"{t_end / wall:.0f}×",
                      f"{row['evaluations']:,}".replace(",", " "), _two_digits(1e6 * wall / row["evaluations"]),
                      speedup))
    return cells


def _two_digits(value: float) -> str:
    """`value` (> 0) to two significant digits, trailing zero kept: 5.0, 0.63, 12."""
    return f"{value:.{max(0, 1 - math.floor(math.log10(value)))}f}"


def format_table(cells) -> str:
    """A Markdown table of `cells`, each column as wide as its widest cell."""
    widths = [max(len(text) for text in column) for column in zip(COLUMNS, *cells)]
    lines = ["| " + " | ".join(f"{text:<{w}}" for text, w in zip(COLUMNS, widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(f"{text:<{w}}" for text, w in zip(row, widths)) + " |" for row in cells]
    return "\n".join(lines)


def parse_table(readme: str):
    """The cells of the README's speed table (between the markers), as text."""
    match = re.search(re.escape(START) + r"\n(.*?)\n" + re.escape(END), readme, re.DOTALL)
    if match is None:
        raise ValueError(f"README.md: no speed table between the markers {START!r} and {END!r}")
    lines = match.group(1).splitlines()
    header = tuple(cell.strip() for cell in lines[0].strip("|").split("|"))
    if header != COLUMNS:
        raise ValueError(f"README.md: speed table columns {header}, expected {COLUMNS}")
    return [tuple(cell.strip() for cell in line.strip("|").split("|")) for line in lines[2:]]


def rewrite(readme: str, cells) -> str:
    """`readme` with the table between the markers replaced by `cells`."""
    parse_table(readme)  # the markers and the columns are there
    start, end = readme.index(START) + len(START), readme.index(END)
    return readme[:start] + "\n" + format_table(cells) + "\n" + readme[end:]


def drift(printed, measured, factor):
    """Messages, one per figure of the `printed` cells that `measured` ones contradict."""
    problems = []
    if [row[:2] for row in printed] != [row[:2] for row in measured]:
        return [f"rows {[row[:2] for row in printed]}, measured {[row[:2] for row in measured]}"]
    for old, new in zip(printed, measured):
        where = f"{old[0]} / {old[1]}"
        if old[4] != new[4]:
            problems.append(f"{where}: rhs evaluations {old[4]} in the README, measured {new[4]}")
        for column in (3, 6):
            if not old[column]:
                continue
            ratio = float(new[column].rstrip("×")) / float(old[column].rstrip("×"))
            if not 1 / factor <= ratio <= factor:
                problems.append(f"{where}: {COLUMNS[column]} {old[column]} in the README, measured "
                                f"{new[column]} (more than {factor:g}x apart)")
    return problems


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of rewriting; exit 1 on drift")
    parser.add_argument("--factor", type=float, default=2.0,
                        help="--check: allowed factor on the real-time factors and speed-ups (> 1)")
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure (the median is kept)")
    parser.add_argument("--t-end", type=float, default=40.0, help="simulated time per run [s]")
    parser.add_argument("--readme", type=Path, default=README, help="the README to rewrite or check")
    args = parser.parse_args()
    if not args.factor > 1:
        parser.error(f"--factor {args.factor!r} must be > 1")
    text = args.readme.read_text(encoding="utf-8")
    printed = parse_table(text)
    pin_one_core()
    rows = measure(twin.Facility.eucentre(), twin.el_centro(), args.t_end, args.repeat)
    measured = table_rows(rows, args.t_end)
    print(format_table(measured))
    if args.check:
        problems = drift(printed, measured, args.factor)
        for problem in problems:
            print(f"drift: {problem}", file=sys.stderr)
        print(f"{args.readme}: speed table {'drifted' if problems else 'holds'}")
        return 1 if problems else 0
    args.readme.write_text(rewrite(text, measured), encoding="utf-8")
    SPEED.write_text(format_table(measured) + "\n", encoding="utf-8")
    print(f"rewrote the speed table of {args.readme} and {SPEED}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
