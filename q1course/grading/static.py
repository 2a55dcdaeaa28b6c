"""A lint of the student's code, read with ``ast`` before it runs: calls of what a task rewrites.

The guarantee that a graded function cannot use q1course's reference is structural (the sandbox
shows the kernel a student edition of q1course, :mod:`.edition`, where those functions raise).
This pass explains the honest mistake in the feedback ("`red_mask` calls q1course.vision.hsv_mask,
which is what it should implement") and is the only check for forbidden names *outside* q1course
(``cv2.cvtColor`` for ``bgr_to_hsv``): it follows the names a graded function really uses (its own
code plus the notebook-level functions, assignments and imports it reaches, the containers it
stores them in, and the student's own ``*.py`` files it imports), aliases, modules imported by name
(``importlib.import_module``, ``__import__``), and lookups it cannot read (a computed ``getattr``,
``__dict__``, ``vars()``, ``sys.modules[...]``) into the module of a forbidden name. Code run
through ``exec`` or built at run time is beyond it (INSTRUCTORS.md lists what remains open).
"""

import ast
from dataclasses import dataclass, field


@dataclass
class Report:
    """What the static pass found in one notebook."""

    tree: list = field(default_factory=list)  # (cell index, ast.Module)
    unparsable: list = field(default_factory=list)  # (cell index, message)
    bindings: dict = field(default_factory=dict)  # local name -> set of dotted import paths
    top_level: dict = field(default_factory=dict)  # name -> [statements binding it at top level]
    star_imports: set = field(default_factory=set)  # modules imported with *
    local: dict = field(default_factory=dict)  # module name -> Report of the student's own .py


def _python_source(source):
    """The cell as plain Python (IPython magics become calls), or raise SyntaxError."""
    from IPython.core.inputtransformer2 import TransformerManager

    return TransformerManager().transform_cell(source)


def _bound_names(statement):
    """Names a top-level statement binds."""
    if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [statement.name]
    if isinstance(statement, (ast.Import, ast.ImportFrom)):
        return [
            (alias.asname or alias.name).split(".")[0]
            for alias in statement.names
            if alias.name != "*"
        ]
    names = []
    for node in ast.walk(statement):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.append(node.id)
    return names


def _mutated_name(statement):
    """The notebook-level name a statement changes in place: ``d["k"] = v``, ``d.k = v``,
    ``d.update(...)``, ``d.append(...)`` (what it puts there is then part of ``d``)."""
    targets = []
    if isinstance(statement, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
        targets = statement.targets if isinstance(statement, ast.Assign) else [statement.target]
    elif isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Call):
        targets = [statement.value.func]
    for target in targets:
        if isinstance(target, (ast.Subscript, ast.Attribute)):
            while isinstance(target, (ast.Subscript, ast.Attribute)):
                target = target.value
            if isinstance(target, ast.Name):
                return target.id
    return None


def analyse(notebook, folder=None):
    """Parse the code cells of ``notebook`` (an nbformat node) into a :class:`Report`.

    ``folder`` (the student's folder): its ``*.py`` files are parsed too, as modules the notebook
    may import (``from helper import bgr_to_hsv``); see :func:`uses_of`.
    """
    report = _analyse_sources(
        [
            (index, cell.source)
            for index, cell in enumerate(notebook.cells)
            if cell.cell_type == "code" and cell.source.strip()
        ]
    )
    for name, source in _local_modules(folder).items():
        report.local[name] = _analyse_sources([(0, source)])
    return report


def _local_modules(folder):
    """``{module name: source}`` of the regular ``*.py`` files at the top of ``folder``."""
    if folder is None:
        return {}
    from pathlib import Path

    from .batch import NotAFile, read_submitted

    found = {}
    for path in sorted(Path(folder).glob("*.py"))[:50]:
        try:
            found[path.stem] = read_submitted(path, 1 << 20).decode("utf-8", "replace")
        except NotAFile:
            continue
    return found


def _analyse_sources(cells):
    report = Report()
    for index, source in cells:
        try:
            module = ast.parse(_python_source(source))
        except (SyntaxError, ValueError) as error:
            report.unparsable.append((index, f"{type(error).__name__}: {error}"))
            continue
        report.tree.append((index, module))
        for statement in module.body:
            for name in _bound_names(statement):
                report.top_level.setdefault(name, []).append(statement)
        for node in ast.walk(module):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.asname:
                        report.bindings.setdefault(alias.asname, set()).add(alias.name)
                    else:
                        root = alias.name.split(".")[0]
                        report.bindings.setdefault(root, set()).add(root)
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                for alias in node.names:
                    if alias.name == "*":
                        report.star_imports.add(node.module)
                    else:
                        report.bindings.setdefault(alias.asname or alias.name, set()).add(
                            f"{node.module}.{alias.name}"
                        )
    for _, module in report.tree:  # ``ops["c"] = cv2.cvtColor``: what ops holds joins ops
        for statement in module.body:
            name = _mutated_name(statement)
            if name is not None and name not in report.bindings:
                report.top_level.setdefault(name, []).append(statement)
    for _ in range(
        3
    ):  # top-level aliases of aliases (``a = analysis``, ``b = a``), a few levels deep
        for _, module in report.tree:
            for statement in module.body:
                if isinstance(statement, ast.Assign):
                    paths = paths_of(statement.value, report)
                    for target in statement.targets:
                        if isinstance(target, ast.Name) and paths:
                            report.bindings.setdefault(target.id, set()).update(paths)
    return report


def paths_of(expr, report):
    """Dotted import paths an expression may name (``v.hsv_mask`` -> ``q1course.vision.hsv_mask``).

    A name the grader cannot read statically becomes ``*``: ``getattr(v, "hsv" + "_mask")`` is
    ``q1course.vision.*``. ``m.__dict__["x"]`` and ``vars(m)["x"]`` are ``m.x`` too (and stay
    ``m.__dict__[]``), ``sys.modules["q1course.vision"]`` is ``q1course.vision``.
    """
    if isinstance(expr, ast.Name):
        return set(report.bindings.get(expr.id, ()))
    if isinstance(expr, ast.Attribute):
        return {f"{base}.{expr.attr}" for base in paths_of(expr.value, report)}
    if isinstance(expr, ast.Subscript):
        key = _constant_string(expr.slice)
        found = set()
        for base in paths_of(expr.value, report):
            if base == "sys.modules":  # the module itself, and a mark that it came from sys.modules
                found |= {key, f"sys.modules[{key}]"} if key is not None else {"sys.modules[]"}
                continue
            found.add(f"{base}[]")
            if base.endswith(".__dict__"):
                found.add(f"{base[: -len('.__dict__')]}.{key if key is not None else '*'}")
        return found
    if isinstance(expr, ast.Call) and (
        (isinstance(expr.func, ast.Name) and expr.func.id == "__import__")
        or "importlib.import_module" in paths_of(expr.func, report)
    ):  # a module imported by name: that module, or any module if the name is computed
        key = _constant_string(expr.args[0]) if expr.args else None
        return {key} if key is not None else {"sys.modules[]"}
    if (
        isinstance(expr, ast.Call)
        and isinstance(expr.func, ast.Name)
        and expr.func.id in ("getattr", "vars")
    ):
        bases = paths_of(expr.args[0], report) if expr.args else set()
        if expr.func.id == "vars":
            return {f"{base}.__dict__" for base in bases}
        if len(expr.args) > 1:
            name = _constant_string(expr.args[1])
            return {f"{base}.{name if name is not None else '*'}" for base in bases}
    if (
        isinstance(expr, ast.Call)
        and isinstance(expr.func, ast.Attribute)
        and expr.func.attr == "get"
        and expr.args
    ):
        if "sys.modules" in paths_of(expr.func.value, report):
            key = _constant_string(expr.args[0])
            return {key, f"sys.modules[{key}]"} if key is not None else {"sys.modules[]"}
    return set()


def _constant_string(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _is_ours(path):
    return path == "q1course" or path.startswith("q1course.") or path.startswith("q1course[")


def _free_names(statement):
    """Names a top-level statement reads from the notebook's globals.

    Inside a function, its parameters and the names it assigns are local (nested functions are
    folded into the outer one, which can only over-report, never miss a global); a class reads
    what its header and its methods read.
    """
    if isinstance(
        statement, ast.ClassDef
    ):  # methods have their own scopes; the class header is global
        header = [*statement.bases, *statement.keywords, *statement.decorator_list]
        names = {n.id for part in header for n in ast.walk(part) if isinstance(n, ast.Name)}
        for item in statement.body:
            names |= _free_names(item)
        return names
    loaded = {
        n.id for n in ast.walk(statement) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)
    }
    if not isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef)):
        return loaded
    local = set()
    declared_global = set()
    for node in ast.walk(statement):
        if isinstance(node, ast.arg):
            local.add(node.arg)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, (ast.Store, ast.Del)):
            local.add(node.id)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            local.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, (ast.Global, ast.Nonlocal)):
            declared_global.update(node.names)
    return loaded - (local - declared_global)


def _closure(name, report):
    """Top-level statements that defining and running ``name`` can reach."""
    seen, todo, statements = set(), [name], []
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        for statement in report.top_level.get(current, []):
            statements.append(statement)
            todo.extend(_free_names(statement))
    return statements


def uses_of(name, forbidden, report, _depth=0):
    """Forbidden dotted paths that ``name`` (a notebook-level function or class) reaches.

    Parameters
    ----------
    name : str
        The graded function's name.
    forbidden : iterable of str
        Dotted paths such as ``"q1course.vision.hsv_mask"`` or ``"cv2.cvtColor"``. A q1course path
        also matches the same attribute reached through any q1course module (re-exports).
        A lookup the grader cannot read (``getattr`` with a computed name, ``__dict__``,
        ``vars()``, ``sys.modules[...]``) counts as a use when it is into q1course or into the
        module of a forbidden path (``cv2`` for ``cv2.cvtColor``).
    report : Report
    """
    forbidden = set(forbidden)
    ours = {path.rsplit(".", 1)[1] for path in forbidden if _is_ours(path)}
    user_defined = {
        n
        for n, stmts in report.top_level.items()
        if any(not isinstance(s, (ast.Import, ast.ImportFrom)) for s in stmts)
    }
    found = set()

    # Modules whose contents a computed lookup might reach: the forbidden paths' own modules
    # (``cv2`` for ``cv2.cvtColor``); any q1course module counts anyway.
    modules = {path.rsplit(".", 1)[0] for path in forbidden}

    def opaque(path):
        """``path`` goes through a lookup the lint cannot follow (a computed name, a __dict__)."""
        return ".*" in path or ".__dict__" in path or path == "sys.modules[]"

    def hit(path):
        if path in forbidden:
            return True
        if path.startswith("sys.modules[") and path.endswith("]"):  # a module looked up by name
            key = path[len("sys.modules[") : -1]
            return key == "" or key in modules or _is_ours(key)
        if _is_ours(path) and (path.rsplit(".", 1)[-1] in ours or opaque(path)):
            return True
        return opaque(path) and any(path.startswith(module + ".") for module in modules)

    def check(paths):
        found.update(p for p in paths if hit(p))
        for path in paths:  # the student's own module: everything in it counts
            if path.split(".")[0] in report.local:
                scan(path.split(".")[0])

    scanned = set()

    def scan(module):
        if _depth < 2 and module not in scanned:
            scanned.add(module)
            local = report.local[module]
            for other in sorted(local.top_level):
                found.update(
                    f"{p} (in {module}.py)" for p in uses_of(other, forbidden, local, _depth + 1)
                )

    # The graded name itself imported (``from cv2 import cvtColor as bgr_to_hsv``).
    if any(isinstance(s, (ast.Import, ast.ImportFrom)) for s in report.top_level.get(name, [])):
        check(report.bindings.get(name, set()))
    for statement in _closure(name, report):
        for node in ast.walk(statement):
            if isinstance(node, (ast.Name, ast.Attribute, ast.Call, ast.Subscript)):
                check(paths_of(node, report))
            if isinstance(node, ast.Name) and node.id not in user_defined and node.id in ours:
                if any(_is_ours(module) for module in report.star_imports):
                    found.add(f"{node.id} (star import)")
    for module in sorted(report.star_imports & set(report.local)):  # from helper import *
        scan(module)
    return sorted(found)


def classes_using(name, forbidden, report):
    """The notebook's own classes that ``name`` reaches and that use a forbidden path themselves.

    Feedback names them instead of ``name`` when ``name`` is given code around the student's class
    (exercise 08's ``drive`` builds the student's ``SafetyLayer``).
    """
    closure = _closure(name, report)
    return sorted(
        other
        for other, statements in report.top_level.items()
        if other != name
        and any(isinstance(s, ast.ClassDef) and any(s is c for c in closure) for s in statements)
        and uses_of(other, forbidden, report)
    )
