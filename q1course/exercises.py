"""Generate ``exercises/`` from ``solutions/`` (nbgrader's markers, without nbgrader).

In every code cell of a solution notebook, each region from a ``### BEGIN SOLUTION`` line to
its ``### END SOLUTION`` line becomes ``# YOUR CODE HERE`` and ``raise NotImplementedError()``
at the marker's indentation; in a Markdown cell (a model answer to an "explain" question) it
becomes ``_YOUR ANSWER HERE_``. Outputs, execution counts and execution timing are cleared;
everything else (Markdown, metadata, cell ids, self-check cells) is kept as it is.

``q1course exercises`` writes the exercises; ``q1course exercises --check`` writes nothing and
exits 1 when an exercise is missing, stale or has no solution left behind it.
"""

import argparse
import re
import sys
from pathlib import Path

import nbformat

BEGIN = re.compile(r"^(?P<indent>[ \t]*)### BEGIN SOLUTION[ \t]*$")
END = re.compile(r"^[ \t]*### END SOLUTION[ \t]*$")


def strip_solutions(source, where="cell", placeholder=None):
    """``source`` with each solution region replaced by a placeholder (default: code that raises).

    Raises
    ------
    ValueError
        When a region is not closed, or an END comes without a BEGIN (naming ``where``).
    """
    lines, inside, indent = [], False, ""
    for number, line in enumerate(source.splitlines(keepends=True), 1):
        begin = BEGIN.match(line.rstrip("\r\n"))
        if begin:
            if inside:
                raise ValueError(
                    f"{where}, line {number}: BEGIN SOLUTION inside another solution region"
                )
            inside, indent = True, begin.group("indent")
            lines.append(
                placeholder or f"{indent}# YOUR CODE HERE\n{indent}raise NotImplementedError()\n"
            )
        elif END.match(line.rstrip("\r\n")):
            if not inside:
                raise ValueError(f"{where}, line {number}: END SOLUTION without BEGIN SOLUTION")
            inside = False
        elif not inside:
            lines.append(line)
    if inside:
        raise ValueError(f"{where}: BEGIN SOLUTION is never closed by END SOLUTION")
    text = "".join(lines)
    # A region at the end of a cell leaves the placeholder's newline: keep the cell's own ending.
    return text[:-1] if text.endswith("\n") and not source.endswith("\n") else text


def exercise_of(solution):
    """The exercise notebook (nbformat node) generated from ``solution`` (an nbformat node)."""
    exercise = nbformat.from_dict(solution)
    for index, cell in enumerate(exercise.cells):
        if cell.cell_type == "code":
            cell.source = strip_solutions(cell.source, f"cell {index + 1}")
            cell.outputs = []
            cell.execution_count = None
        elif cell.cell_type == "markdown":  # a model answer to an "explain" question
            cell.source = strip_solutions(cell.source, f"cell {index + 1}", "_YOUR ANSWER HERE_\n")
        cell.metadata.pop("execution", None)
    return exercise


def _render(notebook):
    return nbformat.writes(notebook, version=4) + "\n"


def plan(solutions_dir, exercises_dir):
    """``{exercise path: text it should have}`` and the exercise files with no solution."""
    solutions_dir, exercises_dir = Path(solutions_dir), Path(exercises_dir)
    wanted = {}
    for path in sorted(solutions_dir.glob("[0-9][0-9]_*.ipynb")):
        solution = nbformat.read(str(path), as_version=4)
        try:
            wanted[exercises_dir / path.name] = _render(exercise_of(solution))
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None
    orphans = sorted(p for p in exercises_dir.glob("*.ipynb") if p not in wanted)
    return wanted, orphans


def stale(solutions_dir, exercises_dir):
    """Human-readable problems: exercises missing, out of date, or without a solution."""
    wanted, orphans = plan(solutions_dir, exercises_dir)
    problems = []
    for path, text in wanted.items():
        if not path.exists():
            problems.append(f"{path}: missing")
        elif path.read_text(encoding="utf-8") != text:
            problems.append(f"{path}: stale (differs from what its solution generates)")
    problems += [f"{path}: has no solution in {solutions_dir}" for path in orphans]
    return problems


def main(argv=None):
    """``q1course exercises [--check] [--solutions DIR] [--exercises DIR]``: the exit code."""
    parser = argparse.ArgumentParser(
        prog="q1course exercises",
        description="Generate exercises/ from solutions/ (or check they match).",
    )
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if exercises/ is stale"
    )
    parser.add_argument(
        "--solutions", default="solutions", help="default: solutions/ in the current folder"
    )
    parser.add_argument(
        "--exercises", default="exercises", help="default: exercises/ in the current folder"
    )
    args = parser.parse_args(argv)
    try:
        if args.check:
            problems = stale(args.solutions, args.exercises)
            for problem in problems:
                print(problem, file=sys.stderr)
            if problems:
                print(
                    "run `q1course exercises` (or `make exercises`) to regenerate", file=sys.stderr
                )
                return 1
            print(f"exercises are up to date with {args.solutions}")
            return 0
        wanted, orphans = plan(args.solutions, args.exercises)
    except ValueError as error:
        print(f"q1course exercises: {error}", file=sys.stderr)
        return 2
    Path(args.exercises).mkdir(parents=True, exist_ok=True)
    for path, text in wanted.items():
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    for path in orphans:
        print(f"warning: {path} has no solution; left alone", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
