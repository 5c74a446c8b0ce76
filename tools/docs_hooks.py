"""MkDocs hooks: pages generated from the code at every build, so they cannot go stale.

* ``equations.md`` — the paper's equations, each linked to the lines that implement it. The
  source is scanned for equation-number comments (``# (3.1)``, ``# ... (3.10)``) and for
  equation numbers in docstrings; nothing is keyed to line numbers by hand, so the table
  follows the code wherever it moves (the compiled kernels included).
* ``source/<module>.md`` — each module's source with line anchors, the targets of those links.
* ``reference/cli.md`` — ``fosmc <command> --help`` of every command.
* ``reference/api/more.md`` — the API of every public module no hand-written API page names.
* ``howto/real-robot.md`` — a placeholder only while the physics work's page is absent.

The functions are importable (``tests/test_docs.py`` checks the scanner on its own).
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "src"

#: The paper's numbered equations: what each one is (Kumar & Chaudhary 2025).
EQUATIONS = {
    "2.1": "Euler–Lagrange model of the robot, M q̈ + V q̇ + F + τ_d = B τ + Aᵀλ",
    "2.2": "nonholonomic constraint: rolling without side slip, A(q) q̇ = 0",
    "2.3": "T(Θ) spans the constraint's null space, A T = 0",
    "2.4": "the chart χ = [y, Θ]: q̇ = T(Θ) χ̇",
    "2.5": "q̈ = Ṫ χ̇ + T χ̈",
    "2.6": "reduced dynamics M̄ χ̈ + V̄ χ̇ + F̄ + τ̄_d = TᵀB τ, M̄ = TᵀMT, V̄ = TᵀMṪ",
    "3.1": "fractional sliding variable r = D^{α+1} χ̄ + χ̄̇ + A χ̄",
    "3.2": "derivative of the sliding variable",
    "3.3": "error dynamics in r",
    "3.4": "error dynamics with the nonlinear function h",
    "3.5": "the unknown function h(z) the network approximates",
    "3.6": "RBF approximation h = Hᵀ ξ(z) + ε",
    "3.7": "Gaussian basis functions ξ_i = exp(−‖z − c_i‖² / σ_i²)",
    "3.8": "reduced error dynamics with the network",
    "3.9": "H∞ tracking performance inequality",
    "3.10": "control law u = Ĥᵀ ξ + P₁ r + P₂ sign(r) + Δ, Δ = Q χ̄ + r / (2π²)",
    "4.1": "weight update law dĤ/dt = Λ_H ξ rᵀ",
    "4.2": "Lyapunov function of the stability proof",
    "5.1": "L² norm of the tracking error (Table 1)",
}

#: Every equation number the paper has (Sections 2–5); other numbers, e.g. a book's (2.54), are not the paper's.
PAPER = {f"2.{k}" for k in range(1, 7)} | {f"3.{k}" for k in range(1, 11)} | {f"4.{k}" for k in range(1, 15)} | {"5.1"}

_NUMBER = re.compile(r"\((\d\.\d{1,2})\)")
_RANGE = re.compile(r"\((\d\.\d{1,2})\)\s*[–-]\s*\((\d\.\d{1,2})\)")


@dataclass(frozen=True)
class Mention:
    """One place in the source that names an equation."""

    equation: str
    module: str  # fosmc.rbf
    path: str  # fosmc/rbf.py (relative to src/)
    line: int
    obj: str  # qualified name of the enclosing function or class ("" at module level)
    kind: str  # "code" (a comment on a line of code) or "doc" (a docstring)
    text: str


def _numbers(text: str) -> list[str]:
    found = set(_NUMBER.findall(text))
    for a, b in _RANGE.findall(text):  # (3.6)–(3.7): every equation in between
        sa, sb = a.split("."), b.split(".")
        if sa[0] == sb[0]:
            found.update(f"{sa[0]}.{k}" for k in range(int(sa[1]), int(sb[1]) + 1))
    return sorted(found & PAPER, key=lambda n: tuple(int(x) for x in n.split(".")))


def _scopes(tree: ast.AST) -> list[tuple[int, int, str, ast.AST]]:
    out = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}.{child.name}" if prefix else child.name
                out.append((child.lineno, child.end_lineno or child.lineno, name, child))
                visit(child, name)
            else:
                visit(child, prefix)

    visit(tree, "")
    return out


def _enclosing(scopes, line: int) -> str:
    best = ""
    for start, end, name, _ in scopes:
        if start <= line <= end and len(name) >= len(best):
            best = name
    return best


def scan(root: Path = SOURCE) -> list[Mention]:
    """Every equation-number comment and docstring mention under ``root`` (a src/ folder)."""
    mentions: list[Mention] = []
    for file in sorted(root.rglob("*.py")):
        rel = file.relative_to(root).as_posix()
        module = rel[:-3].replace("/", ".").removesuffix(".__init__")
        text = file.read_text(encoding="utf-8")
        tree = ast.parse(text)
        scopes = _scopes(tree)
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type == tokenize.COMMENT:
                for number in _numbers(tok.string):
                    mentions.append(Mention(number, module, rel, tok.start[0], _enclosing(scopes, tok.start[0]),
                                            "code", tok.string.lstrip("# ").strip()))
        for node, name in [(tree, "")] + [(n, q) for _, _, q, n in scopes]:
            doc = ast.get_docstring(node, clean=False)
            if not doc:
                continue
            body0 = node.body[0]
            for offset, doc_line in enumerate(doc.splitlines()):
                for number in _numbers(doc_line):
                    mentions.append(Mention(number, module, rel, body0.lineno + offset, name, "doc",
                                            doc_line.strip()))
    return mentions


def _source_page(path: str) -> str:
    return f"source/{path[:-3]}.md"


def _md_escape(text: str) -> str:
    return text.replace("|", r"\|").replace("<", "&lt;").replace("*", r"\*").replace("_", r"\_")


def _code_link(m: Mention, prefix: str) -> str:
    return f"[`{m.path}:{m.line}`]({prefix}{_source_page(m.path)}#__codelineno-0-{m.line})"


def equations_page(mentions: list[Mention], *, prefix: str = "") -> str:
    """The Markdown of ``equations.md`` (links relative to the docs root, with ``prefix``)."""
    numbers = sorted(set(EQUATIONS) | {m.equation for m in mentions}, key=lambda n: tuple(map(int, n.split("."))))
    lines = [
        "# The paper's equations in the code",
        "",
        "Each numbered equation of Kumar & Chaudhary (2025) with the lines of `fosmc` that implement it "
        "(a line of code marked with the equation number in a comment, as in "
        "`r = d_frac + e_dot + A @ e  # (3.1)`) and the docstrings that derive or discuss it. This page is "
        "generated at every documentation build by scanning the source (`tools/docs_hooks.py`), so the links "
        "follow the code when it moves. Equations without code are steps of a derivation or of the stability "
        "proof (Section 4), which the implementation does not need.",
        "",
        "| eq. | what it is | implemented at |",
        "|---|---|---|",
    ]
    sections = []
    for n in numbers:
        code = [m for m in mentions if m.equation == n and m.kind == "code"]
        doc = [m for m in mentions if m.equation == n and m.kind == "doc"]
        title = EQUATIONS.get(n, "")
        anchor = "eq-" + n.replace(".", "-")
        if not code and not doc:
            lines.append(f"| ({n}) | {_md_escape(title)} | — |")
            continue
        first = "<br>".join(_code_link(m, prefix) for m in code) or "(see the docstrings)"
        lines.append(f"| [({n})](#{anchor}) | {_md_escape(title)} | {first} |")
        sections += [f"## ({n}) {_md_escape(title)} {{ #{anchor} }}", ""]
        if code:
            sections += ["Implemented at:", ""]
            sections += [f"- {_code_link(m, prefix)}" + (f" in `{m.obj}`" if m.obj else "")
                         + f" — `{_md_escape(m.text)}`" for m in code]
            sections.append("")
        seen, items = set(), []
        for m in doc:
            label = f"{m.module}.{m.obj}" if m.obj else m.module
            if label in seen:
                continue
            seen.add(label)
            items.append(f"[`{label}`]({prefix}{_source_page(m.path)}#__codelineno-0-{m.line})")
        if items:
            sections += ["Derived or discussed in: " + ", ".join(items) + ".", ""]
    return "\n".join(lines + [""] + sections)


_LINK = re.compile(r"(!?)\[([^\]]*)\]\(([^)\s]+)\)")


def on_page_markdown(markdown, page, config, files):
    """The report snapshot (docs/report/) is fosmc's output, written for its results folder: a link there
    to a file the site does not have (a run's .npz, report.html) becomes plain text instead of a broken link."""
    if not page.file.src_uri.startswith("report/"):
        return markdown
    base = Path(page.file.src_uri).parent

    def fix(match):
        bang, text, target = match.groups()
        if re.match(r"^[a-z]+:|^#", target):
            return match.group(0)
        path = (base / target.split("#")[0]).as_posix()
        parts = []
        for part in path.split("/"):
            if part == "..":
                parts = parts[:-1]
            elif part not in ("", "."):
                parts.append(part)
        if files.get_file_from_path("/".join(parts)) is not None:
            return match.group(0)
        return f"{text} (`{target}` in the results folder)" if not bang else f"*[figure {target}: in the results folder]*"

    return _LINK.sub(fix, markdown)


_SPHINX_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj|ref):(<code>)")


def on_page_content(html, page, config, files):
    """Docstrings use a few Sphinx roles (``:class:`X```): show them as plain code."""
    html = _SPHINX_ROLE.sub(r"\1", html)
    return html.replace("::</p>", ":</p>")


def source_page(path: str) -> str:
    text = (SOURCE / path).read_text(encoding="utf-8")
    fence = "`" * max(4, max((len(m) for m in re.findall(r"`+", text)), default=0) + 1)
    return f"# `{path}`\n\n{fence}python linenums=\"1\"\n{text}{fence}\n"


def cli_page() -> str:
    from typer.testing import CliRunner

    from fosmc.cli import app

    runner = CliRunner()
    env = {"COLUMNS": "100", "NO_COLOR": "1", "TERM": "dumb"}
    parts = ["# Command line", "", "Every `fosmc` command with its options, as `fosmc COMMAND --help` prints them "
             "(generated at build time).", ""]
    commands = [[], ["simulate"], ["scenarios"], ["scenarios", "show"], ["controllers"], ["reproduce"],
                ["montecarlo"], ["sweep"], ["tune"]]
    from fosmc.cli import app as _app  # noqa: F401  (commands registered later still appear below)
    import typer.main

    group = typer.main.get_command(app)
    known = set(getattr(group, "commands", {}))
    commands += [[name] for name in sorted(known) if [name] not in commands]
    for args in commands:
        if args and args[0] not in known:
            continue
        res = runner.invoke(app, [*args, "--help"], env=env)
        body = "\n".join(line.rstrip() for line in res.output.strip("\n").splitlines())
        parts += [f"## `fosmc {' '.join(args)}`".replace("`fosmc `", "`fosmc`"), "", "```text", body, "```", ""]
    return "\n".join(parts)


REAL_ROBOT_PLACEHOLDER = """# The controller on a real robot and in MuJoCo

This page is written with the physics work (issue 10: the `Tracker` one-sample loop and the
MuJoCo plant). Until it lands, see [the controller in your own 1 kHz loop](own-loop.md).
"""


#: Modules the API pages leave out on purpose: the package's lazy index, the command line (it has its own page).
NOT_IN_API = {"fosmc", "fosmc.cli", "fosmc.experiments"}


def public_modules(root: Path = SOURCE) -> list[str]:
    """Every public module of the package (no part of its dotted name starts with ``_``)."""
    out = []
    for file in sorted(root.rglob("*.py")):
        parts = file.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts and not any(p.startswith("_") for p in parts):
            out.append(".".join(parts))
    return out


def more_api_page(docs_dir: Path) -> str:
    """``reference/api/more.md``: the modules no hand-written API page renders (new ones land here)."""
    shown = set()
    for page in sorted((docs_dir / "reference" / "api").glob("*.md")):
        shown.update(re.findall(r"^::: ([\w.]+)", page.read_text(encoding="utf-8"), flags=re.M))
    missing = [m for m in public_modules() if m not in shown and m not in NOT_IN_API]
    lines = ["# API: more modules", ""]
    if not missing:
        lines.append("Every public module is on one of the API pages above.")
    else:
        lines += ["Modules not yet placed on one of the API pages above (generated at build time).", ""]
        lines += [f"::: {m}\n" for m in missing]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- MkDocs events
def on_files(files, config):
    from mkdocs.structure.files import File

    mentions = scan()
    generated = {"equations.md": equations_page(mentions), "reference/cli.md": cli_page(),
                 "reference/api/more.md": more_api_page(Path(config["docs_dir"]))}
    for path in sorted({m.path for m in mentions} | {p.relative_to(SOURCE).as_posix()
                                                      for p in SOURCE.rglob("*.py")}):
        generated[_source_page(path)] = source_page(path)
    if files.get_file_from_path("howto/real-robot.md") is None:
        generated["howto/real-robot.md"] = REAL_ROBOT_PLACEHOLDER
    for uri, content in generated.items():
        existing = files.get_file_from_path(uri)
        if existing is not None and uri != "howto/real-robot.md":
            files.remove(existing)
        if existing is None or uri != "howto/real-robot.md":
            files.append(File.generated(config, uri, content=content))
    return files
