"""The import rules of docs/architecture.md, read from the package's own source: each
layer imports only the layers below it (function-local imports included), nothing
imports JAX's private `jax._src`, and a plain `import dlgjk_jax` loads no face and no
plotting library."""

import ast
import pathlib
import subprocess
import sys

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "dlgjk_jax"
INTERNAL = PACKAGE / "_src"
"""The implementation; the package's other files are its public names, re-exported."""
LAYERS = ("geometry", "robots", "checking", "learning", "planning", "tools", "bench", "cli")
"""Bottom to top: a module may import its own layer and those before it."""
BOTTOM = ("_version", "batching", "compilation_cache", "files")
"""Top-level modules below every layer (they import no layer)."""
FACES = ("tools", "bench", "cli")
"""The faces: the viewer and figures, the benchmarks, and the command line on top."""
FACES_ONLY = ("judges", "mujoco_judge", "public")
"""The test judges (coal, Pinocchio; MuJoCo) and the package's public names: only the
faces import them."""
KNOWN: dict[str, set[str]] = {}
"""Breaches still to mend, each named (none)."""
MODULES = {p.stem for p in INTERNAL.iterdir()}


def imported_modules(path: pathlib.Path) -> set[str]:
    """Every module a source file imports, as absolute `dlgjk_jax...` names (relative
    imports resolved), at any depth of the file."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    package = parts[:-1]  # a module's package; an __init__'s own package
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = list(package[: len(package) - node.level + 1]) if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            out.add(module)
            out.update(f"{module}.{alias.name}" for alias in node.names)
    return out


def layer_of(module: str) -> str | None:
    """The layer (sub-package or top-level module of `_src`) a `dlgjk_jax...` name is
    in; a public name (`dlgjk_jax`, `dlgjk_jax.planning`, ...) is "public"."""
    parts = module.split(".")
    if parts[0] != "dlgjk_jax":
        return None
    if len(parts) < 3 or parts[1] != "_src":
        return "public"
    return parts[2] if parts[2] in MODULES else "public"


SOURCES = sorted(INTERNAL.rglob("*.py"))
PUBLIC_FILES = sorted(p for p in PACKAGE.rglob("*.py") if INTERNAL not in p.parents)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(INTERNAL)))
def test_imports_follow_the_layers(path):
    own = path.relative_to(INTERNAL).parts[0].removesuffix(".py")
    imports = imported_modules(path)
    assert not any(m == "jax._src" or m.startswith("jax._src.") for m in imports)
    if own in ("__init__", "judges", "mujoco_judge"):
        return  # the judges read every layer
    targets = {layer_of(m) for m in imports} - {None, own}
    if own in BOTTOM:
        allowed = set(BOTTOM)
    else:
        allowed = set(BOTTOM) | set(LAYERS[: LAYERS.index(own)])
    if own in FACES:
        allowed |= set(FACES_ONLY)
    allowed |= KNOWN.get(str(path.relative_to(INTERNAL)), set())
    bad = sorted(t for t in targets if t not in allowed)
    assert not bad, f"{path.relative_to(INTERNAL)} imports {bad} (layer {own})"


@pytest.mark.parametrize("path", PUBLIC_FILES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_public_modules_only_re_export_the_implementation(path):
    """Outside `_src`, the package holds its public names and nothing else: imports from
    `_src` (and the standard library), no function or class of its own but a PEP 562
    `__getattr__` that fetches a public name."""
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef | ast.AsyncFunctionDef):
            raise AssertionError(f"{path.name} defines {node.name}")
        if isinstance(node, ast.FunctionDef):
            assert node.name == "__getattr__", f"{path.name} defines {node.name}"
    ours = {m for m in imported_modules(path) if m.startswith("dlgjk_jax")}
    assert all(m.startswith("dlgjk_jax._src") for m in ours), sorted(ours)


def _runtime_imports(path: pathlib.Path, modules: set[str]) -> set[str]:
    """The `_src` modules a source file imports at run time (function-local imports
    included; `if TYPE_CHECKING:` blocks left out), as absolute module names."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    package = parts[:-1]
    tree = ast.parse(path.read_text(), str(path))
    typing_only = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            typing_only.update(id(n) for n in ast.walk(node))
    out = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom):
            base = list(package[: len(package) - node.level + 1]) if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:
                full = f"{module}.{alias.name}"
                out.add(full if full in modules else module)
        elif isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
    return out & modules


def test_no_import_cycles():
    """The `_src` modules' import graph, function-local imports included, has no
    cycle (a lazy import must not hide one)."""

    def name(p):
        parts = p.relative_to(PACKAGE.parent).with_suffix("").parts
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    paths = {name(p): p for p in SOURCES}
    graph = {m: _runtime_imports(p, set(paths)) - {m} for m, p in paths.items()}
    done: set[str] = set()

    def visit(m, trail):
        if m in trail:
            raise AssertionError(" -> ".join(trail[trail.index(m) :] + [m]))
        if m in done:
            return
        for n in sorted(graph[m]):
            visit(n, trail + [m])
        done.add(m)

    for m in sorted(graph):
        visit(m, [])


def test_plain_import_loads_no_face_or_plotting():
    code = (
        "import sys, dlgjk_jax; "
        "faces = ('matplotlib', 'dlgjk_jax.tools', 'dlgjk_jax.bench', 'dlgjk_jax.cli', 'chex', "
        "'dlgjk_jax._src.tools', 'dlgjk_jax._src.bench', 'dlgjk_jax._src.cli'); "
        "bad = [m for m in sys.modules if m.startswith(faces)]; "
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_no_test_module_imports_another():
    """Shared test helpers live in tests/helpers.py and conftest.py, never in a test
    module another one imports."""
    tests = pathlib.Path(__file__).resolve().parent
    for path in sorted(tests.glob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                module = node.module or ""
                assert not module.split(".")[-1].startswith("test_"), (path.name, module)
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    assert not alias.name.split(".")[-1].startswith("test_"), (
                        path.name,
                        alias.name,
                    )


def public_modules() -> set[str]:
    """The modules whose names are public, as the API reference lists them
    (`tools/api_docs.py`, the one place): the notebooks import from these only."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "api_docs", PACKAGE.parent / "tools" / "api_docs.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return set(module.PUBLIC)


@pytest.mark.parametrize(
    "notebook", sorted((PACKAGE.parent / "notebooks").glob("*.ipynb")), ids=lambda p: p.stem
)
def test_notebooks_import_public_names_only(notebook):
    import json

    cells = json.loads(notebook.read_text())["cells"]
    code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    used = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.ImportFrom) and node.module:
            used.add(node.module)
        elif isinstance(node, ast.Import):
            used.update(alias.name for alias in node.names)
    ours = {m for m in used if m.split(".")[0] == "dlgjk_jax"}
    assert ours <= public_modules(), sorted(ours - public_modules())


KERNELS = ("geometry/gjk_distance.py",)
"""The GJK kernel, exempt from the size limits (one algorithm, read as a whole)."""
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 60


def _code_lines(node) -> int:
    """Lines of a function's code, its docstring left out."""
    body = node.body
    first = body[0]
    has_doc = isinstance(first, ast.Expr) and isinstance(
        getattr(first, "value", None), ast.Constant
    )
    start = first.end_lineno + 1 if has_doc and isinstance(first.value.value, str) else first.lineno
    return node.end_lineno - start + 1


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(INTERNAL)))
def test_modules_and_functions_stay_small(path):
    """docs/architecture.md's size rule: no module over 450 lines, no function over 60
    lines of code (docstrings excluded), outside the GJK kernel."""
    if str(path.relative_to(INTERNAL)) in KERNELS:
        return
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_MODULE_LINES, path
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            assert _code_lines(node) <= MAX_FUNCTION_LINES, (path.name, node.name)
