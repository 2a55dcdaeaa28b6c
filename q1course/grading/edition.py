"""The student edition of q1course: the package a graded kernel sees, without the exercise's answer.

:func:`build` copies the installed package into a folder, leaving out the grader's hidden cases
and its lesson modules, and rewrites the modules that hold an exercise's ``forbidden`` q1course
functions (every task's, for any lesson in ``LESSONS``) so that each of them, and each private
helper of its module that only hidden code uses, raises :class:`RuntimeError` "not available
while grading". A forbidden class keeps its fields (its instances still carry data) but each
function in its body raises. A module-level value computed by hidden code when the module is
imported (``Q1_CAMERA = Intrinsics.from_fovy(...)``) is frozen to its value. The sandbox binds
the edition where the package is installed, so every route to the reference (a public name, a
private helper, ``importlib``, ``pkgutil.resolve_name``, reading the source and ``exec``) finds
the stub. Forbidden names outside q1course (``cv2.cvtColor``) are left to :mod:`.static`.
"""

import ast
import compileall
import importlib
import shutil
from pathlib import Path

import q1course

from .tasks import tasks_of

_LEFT_OUT = ("cases", "lesson[0-9]*.py", "__pycache__", "*.pyc")
"""What a graded kernel never gets: hidden cases, the modules computing expected answers, and the
real package's bytecode (the edition compiles its own)."""
MESSAGE = "`{name}` is not available while grading: it is what this exercise asks you to write"
HELPER_MESSAGE = (
    "`{name}` is not available while grading: only what this exercise asks you to write uses it"
)
STUB_MESSAGES = (MESSAGE, HELPER_MESSAGE)
"""What a stubbed reference (or a private helper only references use) raises, by ``{name}``."""


def package_dir():
    """The folder q1course is imported from (the one the sandbox hides behind the edition)."""
    return Path(q1course.__file__).resolve().parent


def hidden_names(lesson):
    """``{module: {top-level name}}`` of the q1course references exercise ``lesson`` may not use."""
    found = {}
    for task in tasks_of(lesson):
        for path in task.forbidden:
            module, _, name = path.rpartition(".")
            if module == "q1course" or module.startswith("q1course."):
                found.setdefault(module, set()).add(name)
    return found


def _raise(name, message):
    return ast.parse(f"raise RuntimeError({message.format(name=name)!r})").body[0]


def _stub_function(node, name, message=MESSAGE):
    docstring = ast.get_docstring(node, clean=False)
    node.body = ([ast.Expr(ast.Constant(docstring))] if docstring is not None else []) + [
        _raise(name, message)
    ]


def _stub_class(node, name, message=MESSAGE):
    for item in node.body:
        if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
            _stub_function(item, f"{name}.{item.name}", message)


def _names_in(node):
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def _calls_hidden(node, hidden):
    """Does the expression ``node`` call a hidden name (``f(...)`` or ``Cls.method(...)``)?"""
    for call in (n for n in ast.walk(node) if isinstance(n, ast.Call)):
        func = call.func
        while isinstance(func, ast.Attribute):
            func = func.value
        if isinstance(func, ast.Name) and func.id in hidden:
            return True
    return False


def rewrite(source, module_name, names):
    """The source of module ``module_name`` with ``names`` (and their private helpers) stubbed.

    Raises
    ------
    ValueError
        When a forbidden name is not defined in the module, or a module-level value computed by
        hidden code cannot be frozen (its ``repr`` does not evaluate back to it).
    """
    tree = ast.parse(source)
    defs = {
        n.name: n
        for n in tree.body
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
    }
    missing = set(names) - set(defs)
    if missing:
        raise ValueError(
            f"{module_name} defines no {sorted(missing)}: check the task's forbidden paths"
        )
    hidden = set(names)
    users = {name: _names_in(node) - {name} for name, node in defs.items()}
    at_top = set().union(*[_names_in(n) for n in tree.body if n not in defs.values()])
    grew = True
    while grew:  # private helpers that nothing but hidden code uses are hidden too
        grew = False
        for name in defs:
            callers = {other for other, used in users.items() if name in used}
            if (
                name.startswith("_")
                and name not in hidden
                and name not in at_top
                and callers
                and callers <= hidden
            ):
                hidden.add(name)
                grew = True
    for index, statement in enumerate(tree.body):
        if statement in defs.values():
            if statement.name in hidden:
                qualified = f"{module_name}.{statement.name}"
                message = MESSAGE if statement.name in names else HELPER_MESSAGE
                (_stub_class if isinstance(statement, ast.ClassDef) else _stub_function)(
                    statement, qualified, message
                )
        elif (
            isinstance(statement, (ast.Assign, ast.AnnAssign))
            and statement.value is not None
            and _calls_hidden(statement.value, hidden)
        ):
            targets = statement.targets if isinstance(statement, ast.Assign) else [statement.target]
            if len(targets) != 1 or not isinstance(targets[0], ast.Name):
                raise ValueError(
                    f"{module_name} line {statement.lineno}: cannot freeze a value computed "
                    "by hidden code"
                )
            module = importlib.import_module(module_name)  # only for values to freeze
            value = getattr(module, targets[0].id)
            text = repr(value)
            try:
                same = eval(text, dict(vars(module))) == value  # noqa: S307 - our own package's repr
            except Exception:
                same = False
            if not same:
                raise ValueError(
                    f"{module_name}.{targets[0].id} is computed by hidden code and its repr "
                    "does not rebuild it"
                )
            statement.value = ast.parse(text, mode="eval").body
        tree.body[index] = statement
    return ast.unparse(ast.fix_missing_locations(tree)) + "\n"


def build(lesson, destination):
    """Write the student edition of exercise ``lesson`` into a new folder ``destination``."""
    source, destination = package_dir(), Path(destination)
    shutil.copytree(source, destination, ignore=shutil.ignore_patterns(*_LEFT_OUT))
    for module_name, names in hidden_names(lesson).items():
        relative = Path(*module_name.split(".")[1:])
        path = destination / relative.with_suffix(".py")
        if not path.exists():
            path = destination / relative / "__init__.py"
        path.write_text(
            rewrite(path.read_text(encoding="utf-8"), module_name, names), encoding="utf-8"
        )
    # Bytecode now, once: the sandbox's copy is read-only, so each kernel would compile it again.
    compileall.compile_dir(str(destination), quiet=1)
    for path in [
        destination,
        *destination.rglob("*"),
    ]:  # readable by the sandbox's user, never writable
        path.chmod(0o755 if path.is_dir() else 0o644)
    return destination
